"""Isolated failures: an orbit that becomes singular mid-run — a
collision, an overflow to inf, a NaN — stops at its last finite state with its
`status` and `stop_step`, and every other orbit of the batch finishes and equals its
solo run bit for bit, for every method of every system."""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np
import pytest

import keplerfast as kf
from _reliability import SystemCase, batch_of, systems

LANES = kf._core.LANES


@dataclass(frozen=True)
class Hostile:
    """A state that goes singular under `system` with step `dt` within `steps` steps."""

    label: str
    system: Any
    state: tuple[float, ...]
    dt: float
    steps: int
    status: str
    #: The regular states it rides with (a SystemCase of the same system).
    company: SystemCase

    @property
    def id(self) -> str:
        return f"{type(self.system).__name__}-{self.label}"


def _hostiles() -> list[Hostile]:
    by_name = {c.cls_name: c for c in systems(integrable=True) if not c.kwargs.get("c")}
    out: list[Hostile] = []
    if "Kepler" in by_name:
        k = by_name["Kepler"]
        out += [
            # A radial plunge from rest: the collision radius is crossed in ~1.1 time units.
            Hostile("plunge-rc", kf.Kepler(collision_radius=0.1), (1, 0, 0, 0, 0, 0), 1e-3, 1500, "collision", k),
            Hostile("plunge-rc-oblique", kf.Kepler(collision_radius=0.05), (0.6, 0.0, 0.8, 0, 0, 0), 1e-3,
                    1500, "collision", k),
            # Runs off to infinity: x overflows after ~3560 steps, then the force is NaN. (A
            # step the company resolves: at dt = 1 their bound orbits turn unbound, which
            # stops them too, as "energy-jump".)
            Hostile("overflow", kf.Kepler(), (1e306, 0, 0, 1e306, 0, 0), 0.05, 8000, "non-finite", k),
            # r³ underflows to zero: the force is -inf at once, then NaN.
            Hostile("force-overflow", kf.Kepler(), (1e-150, 0, 0, 0, 0, 0), 1e-3, 200, "non-finite", k),
        ]
        try:
            kf.Kepler(c=50.0, collision_radius=0.1).energy(np.ones(6))
            rel = kf.Kepler(c=50.0, collision_radius=0.1)
            out.append(Hostile("relativistic-plunge", rel, (1, 0, 0, 0, 0, 0), 1e-3, 1500, "collision", k))
        except (TypeError, ValueError):
            pass
    if "RadialKepler" in by_name:
        k = by_name["RadialKepler"]
        out += [
            # h = 0: a radial fall to r = 0 (r cannot go negative).
            Hostile("plunge", kf.RadialKepler(), (1, 0, 0, 0), 1e-3, 1500, "collision", k),
            # The centrifugal acceleration h²/r³ overflows to inf at once.
            Hostile("force-overflow", kf.RadialKepler(), (1e-120, 0, 0, 1e230), 1e-3, 200, "non-finite", k),
        ]
    if "SimplePendulum" in by_name:
        k = by_name["SimplePendulum"]
        out.append(Hostile("overflow", kf.SimplePendulum(), (0, 1e306), 1.0, 400, "non-finite", k))
    if "SphericalPendulum" in by_name:
        k = by_name["SphericalPendulum"]
        out.append(Hostile("overflow", kf.SphericalPendulum(), (1.0, 0.0, 1e308, 1e308), 1e-2, 100, "non-finite", k))
    if "TwoBody" in by_name:
        k = by_name["TwoBody"]
        out += [
            Hostile("head-on", kf.TwoBody(1.0, 0.5, collision_radius=0.1), (1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0),
                    1e-3, 1500, "collision", k),
            Hostile("overflow", kf.TwoBody(1.0, 0.5), (1e306, 0, 0, 0, 0, 0, 1e306, 0, 0, 0, 0, 0), 0.05, 8000,
                    "non-finite", k),
        ]
    return out


HOSTILES = _hostiles()

def _time_transformed(h: Hostile, method: str) -> bool:
    """Whether `dt` is a step in a transformed time: the physical step then shrinks near
    r = 0, so a plunge takes more of its steps, and the regularised flow stays finite
    where the force itself overflows."""
    return method in h.system.time_transformed_methods


def _steps(h: Hostile, method: str) -> int:
    return h.steps * (10 if _time_transformed(h, method) else 1)


def _expected(h: Hostile, method: str) -> set[str]:
    if _time_transformed(h, method) and h.label == "force-overflow":
        # ∇U/U = -r/r² is finite where GM r/r³ overflows; the fall from rest then
        # reaches r = 0 itself, a collision.
        return {h.status, "ok", "collision"}
    return {h.status}


def _refused(h: Hostile, method: str) -> bool:
    """A time-transformed method carries the orbit's energy along; where that overflows
    (|v| ~ 1e306) it refuses the state at once, before any work: also correct."""
    if not _time_transformed(h, method):
        return False
    try:
        kf.Simulation(h.system, np.array(h.state), h.dt, method=method)
    except ValueError as exc:
        assert "y0" in str(exc)
        return True
    return False


def _cases():
    return [pytest.param(h, m, id=f"{h.id}-{m}") for h in HOSTILES for m in h.system.methods]


def _solo(h: Hostile, y, method: str, save_every: int | None, steps: int | None = None):
    # A hostile orbit's last regular steps may already carry its energy far off: that
    # warning is expected here (tests/test_integrate.py checks it).
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", kf.EnergyDriftWarning)
        return kf.integrate(h.system, np.asarray(y), h.dt, _steps(h, method) if steps is None else steps,
                            method=method, save_every=save_every)


def _saved_steps(steps: int, k: int | None) -> np.ndarray:
    if k is None:
        return np.array([0, steps])
    at = np.arange(steps // k + 1) * k
    return at if steps % k == 0 else np.append(at, steps)


def _assert_stopped_properly(h: Hostile, tr, save_every: int | None, method: str) -> None:
    """The stop: the expected status, before the end, at a finite state, NaN after."""
    assert tr.status in _expected(h, method)
    if tr.status == "ok":
        assert np.all(np.isfinite(tr.y)) and tr.stop_step == _steps(h, method)
        return
    s = int(tr.stop_step)
    assert 0 <= s < _steps(h, method)
    assert np.all(np.isfinite(tr.final))
    steps_at = _saved_steps(_steps(h, method), save_every)
    assert np.all(np.isfinite(tr.y[steps_at <= s])), "states up to the stop must be regular"
    assert np.all(np.isnan(tr.y[steps_at > s])), "states after the stop must be NaN"
    if s in steps_at:
        assert np.array_equal(tr.y[list(steps_at).index(s)], tr.final)


@pytest.mark.parametrize("h,method", _cases())
def test_hostile_orbit_stops_at_its_last_regular_state(h: Hostile, method: str) -> None:
    if _refused(h, method):
        return
    tr = _solo(h, h.state, method, save_every=7)
    _assert_stopped_properly(h, tr, 7, method)
    if tr.status == "ok":
        return
    s = int(tr.stop_step)
    # Exactly there, whatever the chunking: s steps run clean to the same state, and
    # s + 1 steps stop at s again.
    upto = _solo(h, h.state, method, None, steps=s)
    assert upto.status == "ok" and upto.stop_step == s
    assert np.array_equal(upto.final, tr.final)
    one_more = _solo(h, h.state, method, None, steps=s + 1)
    assert one_more.status == tr.status and one_more.stop_step == s
    assert np.array_equal(one_more.final, tr.final)


def _batch_with(h: Hostile, n: int, positions: list[int]) -> np.ndarray:
    company = batch_of(h.company, n)
    if company.shape[-1] != len(h.state):
        raise AssertionError("company of another dimension")
    for p in positions:
        company[p] = h.state
    return company


@pytest.mark.parametrize("h,method", _cases())
def test_hostile_orbit_does_not_disturb_the_batch(h: Hostile, method: str) -> None:
    """Lane 0, a middle lane, the last lane of a full block and the last orbit of a
    partial block go singular; every orbit equals its solo run bit for bit."""
    n = LANES + 5
    positions = [0, 7, LANES - 1, n - 1]
    y = _batch_with(h, n, positions)
    if _refused(h, method):
        with pytest.raises(ValueError, match="y0"):
            kf.integrate(h.system, y, h.dt, _steps(h, method), method=method, save_every=50)
        return
    tr = kf.integrate(h.system, y, h.dt, _steps(h, method), method=method, save_every=50)
    ok = [i for i in range(n) if i not in positions]
    for i in positions + ok[:3] + ok[-3:] + [ok[len(ok) // 2]]:
        solo = _solo(h, y[i], method, save_every=50)
        assert np.array_equal(tr.y[i], solo.y, equal_nan=True), f"orbit {i} differs from its solo run"
        assert np.array_equal(tr.final[i], solo.final)
        assert tr.status[i] == solo.status and tr.stop_step[i] == solo.stop_step
    assert len(set(tr.status[positions])) == 1 and set(tr.status[positions]) <= _expected(h, method)
    assert set(tr.status[ok]) == {"ok"}
    assert np.all(tr.stop_step[ok] == _steps(h, method))
    assert np.all(np.isfinite(tr.y[ok]))


def _chunking_cases():
    out = []
    for h in HOSTILES:
        for m in h.system.methods:
            out.append(pytest.param(h, m, id=f"{h.id}-{m}"))
    return out


@pytest.mark.parametrize("h,method", _chunking_cases())
def test_stop_does_not_depend_on_chunking(h: Hostile, method: str) -> None:
    """Where the engine's calls and fault checks fall (save_every, the run's length,
    Simulation.step pieces) never changes whether, where or why an orbit stops."""
    if _refused(h, method):
        return
    n = _steps(h, method)
    runs = [_solo(h, h.state, method, k) for k in (None, 1, 7, 64, n)]
    sim = kf.Simulation(h.system, np.array(h.state), h.dt, method=method)
    for piece in (1, 1, 5, 63, 2, 64, 129):
        sim.step(min(piece, n - sim.steps_done))
    sim.step(n - sim.steps_done)
    first = runs[0]
    for tr in runs[1:]:
        assert (tr.status, tr.stop_step) == (first.status, first.stop_step)
        assert np.array_equal(tr.final, first.final)
    assert (sim.status, sim.stop_step) == (first.status, first.stop_step)
    assert np.array_equal(sim.state, first.final)
    if first.status == "ok":
        return
    # A run that ends on any step before the stop saw nothing; one that ends after it
    # stops there.
    s = int(first.stop_step)
    for end in sorted({1, 2, 3, 7, 8, s, s + 1, min(s + 2, n)} - {0}):
        tr = _solo(h, h.state, method, None, steps=end)
        if end <= s:
            assert tr.status == "ok" and tr.stop_step == end, end
        else:
            assert (tr.status, tr.stop_step) == (first.status, s), end


@pytest.mark.parametrize("h", HOSTILES, ids=lambda h: h.id)
def test_whole_block_singular(h: Hostile) -> None:
    """Every orbit of a block stops (no running lane is left to park the stopped ones
    on); the next block is untouched."""
    n = 2 * LANES + 3
    y = _batch_with(h, n, list(range(LANES)))
    tr = kf.integrate(h.system, y, h.dt, h.steps, method="leapfrog")
    solo_bad = _solo(h, h.state, "leapfrog", None)
    assert np.all(tr.status[:LANES] == h.status)
    assert np.all(tr.stop_step[:LANES] == solo_bad.stop_step)
    assert np.all(tr.final[:LANES] == solo_bad.final)
    for i in (LANES, n - 1):
        solo = _solo(h, y[i], "leapfrog", None)
        assert solo.status == "ok"
        assert np.array_equal(tr.y[i], solo.y)


@pytest.mark.parametrize("h", HOSTILES, ids=lambda h: h.id)
def test_faults_do_not_depend_on_threads_or_batching(h: Hostile) -> None:
    n = 3 * LANES
    y = _batch_with(h, n, [1, LANES + 2, 2 * LANES + 3])
    a = kf.integrate(h.system, y, h.dt, h.steps, method="yoshida4", threads=1)
    b = kf.integrate(h.system, y, h.dt, h.steps, method="yoshida4", threads=2)
    c = kf.integrate(h.system, y[::-1].copy(), h.dt, h.steps, method="yoshida4", threads=2)
    for other in (b,):
        assert np.array_equal(a.y, other.y, equal_nan=True)
        assert np.array_equal(a.status, other.status) and np.array_equal(a.stop_step, other.stop_step)
    assert np.array_equal(a.y, c.y[::-1], equal_nan=True)
    assert np.array_equal(a.stop_step, c.stop_step[::-1])


@pytest.mark.parametrize("h", HOSTILES, ids=lambda h: h.id)
def test_simulation_stepping_stops_the_same(h: Hostile) -> None:
    """Simulation.step in uneven pieces stops at the same step and state as integrate."""
    ref = _solo(h, h.state, "leapfrog", None)
    y = _batch_with(h, 4, [2])
    sim = kf.Simulation(h.system, y, h.dt, method="leapfrog")
    for piece in (1, 63, 64, 65, 3, h.steps):
        sim.step(min(piece, h.steps - sim.steps_done))
        if sim.steps_done >= h.steps:
            break
    sim.step(h.steps - sim.steps_done)
    assert sim.status[2] == ref.status and sim.stop_step[2] == ref.stop_step
    assert np.array_equal(sim.state[2], ref.final)
    assert list(sim.status[[0, 1, 3]]) == ["ok"] * 3
    # Stepping a stopped orbit further changes nothing about it.
    before = sim.state[2].copy()
    sim.step(10)
    assert np.array_equal(sim.state[2], before) and sim.stop_step[2] == ref.stop_step


@pytest.mark.parametrize("h", HOSTILES, ids=lambda h: h.id)
def test_monitor_and_diagnostics_survive_a_fault(h: Hostile) -> None:
    y = _batch_with(h, 3, [1])
    tr = kf.integrate(h.system, y, h.dt, h.steps, method="leapfrog", save_every=100, monitor=True)
    assert tr.status[1] == h.status
    assert np.all(np.isfinite(tr.max_energy_error[[0, 2]]))
    with np.errstate(all="ignore"):
        err = tr.energy_error()
    assert err.shape == tr.y.shape[:-1]
    assert np.all(np.isfinite(err[[0, 2]]))


# ------------------------------------------------------------------------------------
# Exact expectations, derived by hand
# ------------------------------------------------------------------------------------


@pytest.mark.parametrize("method", ["leapfrog", "rk4"])
def test_exact_hit_of_r_zero_is_a_collision(method: str) -> None:
    """x = 1 - k/1024 exactly (a force of 1e-300 moves nothing): the 1024th step lands
    on r = 0 exactly, so the orbit stops after 1023 steps at x = 1/1024."""
    sys_ = kf.Kepler(gm=1e-300)
    y = np.array([[1.0, 0, 0, -1.0, 0, 0], [1.0, 0, 0, 0, 1e-150, 0]])
    tr = kf.integrate(sys_, y, 2.0**-10, 2000, method=method, save_every=1023)
    assert tr.status[0] == "collision" and tr.stop_step[0] == 1023
    assert np.array_equal(tr.final[0], [2.0**-10, 0, 0, -1.0, 0, 0])
    assert np.array_equal(tr.y[0, 1], tr.final[0]) and np.all(np.isnan(tr.y[0, 2:]))
    assert tr.status[1] == "ok"


def _leapfrog_plain(gm: float, y0: np.ndarray, h: float, steps: int, rc: float) -> tuple[int, np.ndarray]:
    """A kick-drift-kick leapfrog in numpy, the same IEEE operations as the core's plain
    (uncompensated) update: the step before the first one that meets r <= rc or a
    non-finite value, and the state there."""
    x, v = y0[:3].copy(), y0[3:].copy()

    def rate(x):
        r2 = x[0] * x[0] + x[1] * x[1] + x[2] * x[2]
        return (-gm / (r2 * np.sqrt(r2))) * x, r2

    a, _ = rate(x)
    half = 0.5 * h
    for n in range(steps):
        x0, v0 = x.copy(), v.copy()
        v = v + half * a
        x = x + h * v
        a, r2 = rate(x)
        v = v + half * a
        if r2 <= rc * rc or not (np.all(np.isfinite(x)) and np.all(np.isfinite(v))):
            return n, np.concatenate([x0, v0])
    return steps, np.concatenate([x, v])


@pytest.mark.parametrize("rc", [0.3, 0.1, 0.02])
@pytest.mark.parametrize("lane", [0, 13])
def test_collision_step_matches_an_independent_leapfrog(rc: float, lane: int) -> None:
    y0 = np.array([1.0, 0.01, 0.0, 0.0, 0.02, 0.0])
    with np.errstate(all="ignore"):
        n, state = _leapfrog_plain(1.0, y0, 1e-3, 1500, rc)
    assert n < 1500
    y = batch_of(next(c for c in systems() if c.cls_name == "Kepler"), LANES)
    y[lane] = y0
    tr = kf.integrate(kf.Kepler(collision_radius=rc), y, 1e-3, 1500, method="leapfrog", compensated=False)
    assert tr.status[lane] == "collision" and tr.stop_step[lane] == n
    assert np.array_equal(tr.final[lane], state)


def test_state_at_the_singularity_stops_at_once_or_is_refused() -> None:
    """A Kepler state at r = 0 has no force: refused, or stopped at step 0 as given."""
    y = np.array([[0.0, 0, 0, 0.5, 0, 0], [1.0, 0, 0, 0, 1.0, 0]])
    try:
        tr = kf.integrate(kf.Kepler(), y, 1e-3, 100)
    except ValueError as exc:
        assert "y0" in str(exc)
        return
    assert tr.status[0] in ("collision", "non-finite") and tr.stop_step[0] == 0
    assert np.array_equal(tr.final[0], y[0])
    assert tr.status[1] == "ok"


def test_state_too_large_for_internal_coordinates_is_refused() -> None:
    """h = r² φ̇ of r = 1e306 overflows: a clear ValueError, not an orbit that starts NaN."""
    with pytest.raises(ValueError, match="y0"):
        kf.integrate(kf.RadialKepler(), [[1.0, 0, 0, 1.0], [1e306, 0, 1e306, 0.5]], 1.0, 10)


@pytest.mark.parametrize("method", ["leapfrog", "yoshida4", "rk4"])
def test_radial_plunge_through_the_origin_is_a_collision(method: str) -> None:
    tr = kf.integrate(kf.Kepler(), [1.0, 0, 0, 0, 0, 0], 1e-3, 3000, method=method)
    assert tr.status == "collision"
    assert tr.stop_step < 1200  # free fall from r = 1 takes π/(2√2) ≈ 1.11
