"""Long-horizon accuracy: the exact Kepler drift ("kepler"), Wisdom–Holman
("wh", "wh4", "wh6") and the time-transformed leapfrog ("logh", "logh4"), each checked
against an exact reference: the universal-variable solution (`kf.propagate_kepler`) or,
with the relativistic term, a kahanli8 run at a step small enough to be exact to
round-off. Orders are measured here (test_convergence.py lists these methods in
ORDER_TESTED_ELSEWHERE)."""

from __future__ import annotations

import numpy as np
import pytest

import keplerfast as kf
from conftest import kepler_state, period

LANES = kf._core.LANES
WH_FAMILY = ("wh", "wh4", "wh6")
LOGH_FAMILY = ("logh", "logh4")
NEW_METHODS = ("kepler",) + WH_FAMILY + LOGH_FAMILY

#: Steps per period at which the exact-drift runs sample their orbits: not a divisor
#: of the period, so the steps fall on ever new phases.
STEPS_PER_PERIOD = 137.3


def tilted(e: float, true_anomaly: float, gm: float = 1.0, a: float = 1.0) -> np.ndarray:
    return kepler_state(gm=gm, a=a, e=e, inclination=0.7, raan=1.1, arg_peri=2.0, true_anomaly=true_anomaly)


def hyperbola(e: float, true_anomaly: float) -> np.ndarray:
    """An unbound orbit of semi-latus rectum 1 (GM = 1), in the x-y plane."""
    r = 1.0 / (1.0 + e * np.cos(true_anomaly))
    pos = r * np.array([np.cos(true_anomaly), np.sin(true_anomaly), 0.0])
    vel = np.array([-np.sin(true_anomaly), e + np.cos(true_anomaly), 0.0])
    return np.concatenate([pos, vel])


def relative_position_error(y: np.ndarray, exact: np.ndarray) -> np.ndarray:
    return np.linalg.norm(y[..., :3] - exact[..., :3], axis=-1) / np.linalg.norm(exact[..., :3], axis=-1)


def eccentricity_angle(gm: float, y: np.ndarray) -> np.ndarray:
    """The direction of the eccentricity (Laplace–Runge–Lenz) vector in the orbital plane x-y."""
    r, v = y[..., :3], y[..., 3:]
    e_vec = np.cross(v, np.cross(r, v)) / gm - r / np.linalg.norm(r, axis=-1)[..., None]
    return np.arctan2(e_vec[..., 1], e_vec[..., 0])


# --- "kepler": the exact Kepler flow, step by step -------------------------------------


@pytest.mark.parametrize(
    "states,tolerance",
    [
        pytest.param([tilted(e, nu) for e in (0.0, 0.2, 0.5) for nu in (0.0, 2.0, np.pi)], 1e-10, id="e<=0.5"),
        pytest.param([tilted(e, nu) for e in (0.7, 0.9, 0.95, 0.99) for nu in (2.0, np.pi)], 1e-9, id="e<=0.99"),
    ],
)
def test_kepler_follows_the_exact_solution_of_ellipses(states: list[np.ndarray], tolerance: float) -> None:
    # 10^4 steps, ~73 periods. Where the orbit ends near a pericentre of e = 0.99 the
    # along-track error is magnified ~(1 - e)^-3/2 relative to |r|: these runs end
    # away from it, where the relative error measures the integrator, not that lever.
    y0 = np.array(states)
    dt = period(1.0, 1.0) / STEPS_PER_PERIOD
    final = kf.integrate(kf.Kepler(), y0, dt, 10**4, method="kepler").final
    exact = kf.propagate_kepler(1.0, y0, 10**4 * dt)
    assert np.max(relative_position_error(final, exact)) < tolerance


def test_kepler_follows_the_exact_solution_of_hyperbolas() -> None:
    # In from true anomaly -1.3 rad, through the pericentre, far out.
    y0 = np.array([hyperbola(e, -1.3) for e in (1.05, 1.5, 3.0, 10.0)])
    final = kf.integrate(kf.Kepler(), y0, 2e-3, 10**4, method="kepler").final
    exact = kf.propagate_kepler(1.0, y0, 10**4 * 2e-3)
    assert np.all(np.linalg.norm(final[:, :3], axis=-1) > 10.0)
    assert np.max(relative_position_error(final, exact)) < 1e-10


def test_kepler_is_exact_at_any_step() -> None:
    # No truncation error: ten steps of a tenth of a period at e = 0.9 are one period.
    y0 = tilted(0.9, 1.0)
    dt = period(1.0, 1.0) / 10
    final = kf.integrate(kf.Kepler(), y0, dt, 10, method="kepler").final
    assert np.max(relative_position_error(final, y0)) < 1e-13


def test_kepler_runs_backwards() -> None:
    y0 = tilted(0.5, 2.0)
    dt = period(1.0, 1.0) / STEPS_PER_PERIOD
    there = kf.integrate(kf.Kepler(), y0, dt, 2000, method="kepler").final
    back = kf.integrate(kf.Kepler(), there, -dt, 2000, method="kepler").final
    assert np.max(relative_position_error(back, y0)) < 1e-12


def test_kepler_is_for_the_newtonian_problem_only() -> None:
    # The Kepler flow alone would silently drop the relativistic term.
    relativistic = kf.Kepler(1.0, c=10.0)
    assert "kepler" in kf.Kepler().methods and "kepler" not in relativistic.methods
    assert set(WH_FAMILY + LOGH_FAMILY) <= set(relativistic.methods)
    with pytest.raises(ValueError, match="valid methods are .*wh"):
        kf.integrate(relativistic, tilted(0.3, 0.0), 0.01, 10, method="kepler")


# --- faults of the exact drift ----------------------------------------------------------


def test_a_pericentre_inside_the_collision_radius_between_two_steps_is_a_collision() -> None:
    # e = 0.95, q = 0.05; steps of a third of a period straddle each pericentre.
    y0 = kepler_state(e=0.95, true_anomaly=np.pi)
    dt = period(1.0, 1.0) / 3
    hit = kf.integrate(kf.Kepler(collision_radius=0.06), y0, dt, 30, method="kepler")
    miss = kf.integrate(kf.Kepler(collision_radius=0.04), y0, dt, 30, method="kepler")
    assert hit.status == "collision" and hit.stop_step == 1
    assert miss.status == "ok"


def test_a_failed_kepler_solve_stops_that_orbit_alone() -> None:
    # |v|² |r|/GM overflows inside the solver: the drift turns the lane NaN.
    y0 = np.array([tilted(0.3, 0.0)] * 5)
    y0[2] = [1.0, 0.0, 0.0, 0.0, 1e300, 0.0]
    tr = kf.integrate(kf.Kepler(), y0, 0.01, 100, method="kepler")
    assert list(tr.status) == ["ok", "ok", "non-finite", "ok", "ok"]
    assert tr.stop_step[2] == 0 and np.array_equal(tr.final[2], y0[2])
    solo = kf.integrate(kf.Kepler(), y0[0], 0.01, 100, method="kepler")
    assert np.array_equal(tr.final[0], solo.final)


# --- Wisdom–Holman on Kepler with c ---------------------------------------------------------


def _wh_error(c: float, method: str, steps: int) -> float:
    """Position error after one period against a kahanli8 reference at P/4000."""
    system = kf.Kepler(1.0, c=c)
    y0 = kepler_state(e=0.3, inclination=0.5, raan=0.3, arg_peri=1.0, true_anomaly=0.4)
    t_end = period(1.0, 1.0)
    reference = kf.integrate(system, y0, t_end / 4000, 4000, method="kahanli8").final
    final = kf.integrate(system, y0, t_end / steps, steps, method=method).final
    return float(np.linalg.norm(final[:3] - reference[:3]))


@pytest.mark.parametrize("method,steps", [("wh", 100), ("wh4", 50), ("wh6", 25)])
def test_wisdom_holman_order(method: str, steps: int) -> None:
    order = kf.Kepler(c=10.0).method_orders[method]
    measured = np.log2(_wh_error(10.0, method, steps) / _wh_error(10.0, method, 2 * steps))
    assert measured == pytest.approx(order, abs=0.35)


def test_wisdom_holman_error_is_proportional_to_the_perturbation() -> None:
    # Doubling c quarters the perturbation and with it wh's error; the Kepler part
    # contributes none (the leapfrog's error, by contrast, stays).
    ratio = _wh_error(50.0, "wh", 100) / _wh_error(100.0, "wh", 100)
    assert ratio == pytest.approx(4.0, rel=0.1)
    assert _wh_error(100.0, "wh", 100) < 1e-3 * _wh_error(100.0, "leapfrog", 100)


def test_newtonian_wisdom_holman_is_the_exact_flow() -> None:
    y0 = tilted(0.5, 2.0)
    dt = period(1.0, 1.0) / STEPS_PER_PERIOD
    exact = kf.propagate_kepler(1.0, y0, 1000 * dt)
    for method in WH_FAMILY:
        final = kf.integrate(kf.Kepler(), y0, dt, 1000, method=method).final
        assert relative_position_error(final, exact) < 1e-12, method


def test_mercury_perihelion_advance() -> None:
    """43″ per century from the first post-Newtonian term, SI units, wh at 300 steps per
    orbit. The eccentricity vector is compared at the start and after a whole number of
    (Newtonian) periods, where its short-period oscillation cancels."""
    gm, a, e, c = 1.32712440018e20, 5.7909e10, 0.2056, 299792458.0
    q = a * (1.0 - e)
    y0 = np.array([q, 0.0, 0.0, 0.0, np.sqrt(gm / a * (1.0 + e) / (1.0 - e)), 0.0])
    orbit = period(gm, a)
    per_orbit, orbits = 300, 415  # 415 orbits: a century
    tr = kf.integrate(kf.Kepler(gm, c=c), y0, orbit / per_orbit, per_orbit * orbits, method="wh")
    turned = np.unwrap(eccentricity_angle(gm, tr.y))
    century = 36525.0 * 86400.0
    arcsec_per_century = (turned[-1] - turned[0]) / (orbits * orbit) * century * (180.0 / np.pi) * 3600.0
    assert arcsec_per_century == pytest.approx(42.98, rel=1e-3)


# --- logh: the time-transformed leapfrog ----------------------------------------------------


def _logh_run(method: str, steps_per_orbit: int, orbits: int, e: float = 0.99, save_every: int | None = None):
    """logh over `orbits` orbits (a = 1, GM = 1) from the apocentre. An orbit is
    ∫ U dt = GM P ⟨1/r⟩ = GM P/a = 2π of transformed time, whatever e."""
    y0 = kepler_state(e=e, inclination=0.4, raan=0.2, arg_peri=0.9, true_anomaly=np.pi)
    ds = 2.0 * np.pi / steps_per_orbit
    return y0, kf.integrate(kf.Kepler(), y0, ds, steps_per_orbit * orbits, method=method, save_every=save_every)


@pytest.mark.parametrize("method", LOGH_FAMILY)
@pytest.mark.parametrize("steps_per_orbit", [100, 1000])
def test_logh_keeps_the_orbit_exactly(method: str, steps_per_orbit: int) -> None:
    # Position half step – velocity step – position half step: the discrete orbit of the
    # pure Kepler problem is exactly Keplerian, even at 100 steps per orbit at e = 0.99.
    y0, tr = _logh_run(method, steps_per_orbit, 100, save_every=steps_per_orbit)
    start, saved = kf.elements(1.0, y0), kf.elements(1.0, tr.y)
    assert np.max(np.abs(saved.e - start.e)) < 1e-11
    assert np.max(np.abs(saved.ell / start.ell - 1.0)) < 1e-11
    assert np.max(np.abs(tr.energy_error())) < 1e-11


def test_logh_phase_follows_the_exact_solution() -> None:
    # Only the phase errs: against the exact state at each saved physical time, the
    # position is off along the orbit by ~1.5e-4 a after 100 orbits at 1000 steps each.
    y0, tr = _logh_run("logh", 1000, 100, save_every=1000)
    exact = kf.propagate_kepler(1.0, y0, tr.t)
    assert tr.t[-1] == pytest.approx(100 * period(1.0, 1.0), rel=1e-5)
    assert np.max(np.linalg.norm(tr.y[:, :3] - exact[:, :3], axis=-1)) < 2e-4


@pytest.mark.parametrize("method", ["logh", "logh4"])
def test_logh_order(method: str) -> None:
    order = kf.Kepler().method_orders[method]
    # The phase error at the reported physical time, after 10 orbits at e = 0.9.
    errors = []
    for n in (200, 400):
        y0, tr = _logh_run(method, n, 10, e=0.9)
        exact = kf.propagate_kepler(1.0, y0, tr.t[-1])
        errors.append(np.linalg.norm(tr.final[:3] - exact[:3]))
    assert np.log2(errors[0] / errors[1]) == pytest.approx(order, abs=0.35)


@pytest.mark.parametrize("method", ["logh", "logh4"])
def test_relativistic_logh_order(method: str) -> None:
    # With c the orbit is no longer kept exactly: the position error (against kahanli8
    # run to the very physical time logh reports) and the peak energy error both
    # converge at the method's order.
    system = kf.Kepler(1.0, c=10.0)
    order = system.method_orders[method]
    y0 = kepler_state(e=0.6, inclination=0.4, true_anomaly=1.0)
    errors, energy_errors = [], []
    for n in (200, 400):
        tr = kf.integrate(system, y0, 2 * np.pi / n, 3 * n, method=method, monitor=True)
        reference = kf.integrate(system, y0, float(tr.t[-1]) / 6000, 6000, method="kahanli8").final
        errors.append(np.linalg.norm(tr.final[:3] - reference[:3]))
        energy_errors.append(float(tr.max_energy_error))
    assert np.log2(errors[0] / errors[1]) == pytest.approx(order, abs=0.35)
    assert np.log2(energy_errors[0] / energy_errors[1]) == pytest.approx(order, abs=0.35)


def test_logh_times_have_the_batch_shape() -> None:
    y0 = np.array([[tilted(e, nu) for nu in (0.0, 1.0, 2.0)] for e in (0.5, 0.9)])
    tr = kf.integrate(kf.Kepler(), y0, 0.01, 100, method="logh", save_every=30)
    assert tr.t.shape == (2, 3, 5) and tr.y.shape == (2, 3, 5, 6) and tr.final.shape == (2, 3, 6)
    assert np.all(tr.t[..., 0] == 0.0) and np.all(np.diff(tr.t, axis=-1) > 0.0)
    sim = kf.Simulation(kf.Kepler(), y0, 0.01, method="logh").step(100)
    assert sim.t.shape == (2, 3) and np.array_equal(sim.t, tr.t[..., -1])
    assert np.array_equal(sim.state, tr.final)
    lone = kf.integrate(kf.Kepler(), y0[0, 0], 0.01, 100, method="logh")
    assert lone.t.shape == (2,) and lone.t[-1] == tr.t[0, 0, -1]
    assert isinstance(kf.Simulation(kf.Kepler(), y0[0, 0], 0.01, method="logh").t, float)


def test_logh_runs_backwards_in_time() -> None:
    y0 = tilted(0.9, 2.0)
    there = kf.Simulation(kf.Kepler(), y0, 0.01, method="logh").step(500)
    back = kf.integrate(kf.Kepler(), there.state, -0.01, 500, method="logh")
    assert np.all(np.diff(back.t) < 0.0) and back.t[-1] == pytest.approx(-there.t, rel=1e-12)
    assert np.max(relative_position_error(back.final, y0)) < 1e-12


def test_logh_checkpoint_resumes_bit_for_bit(tmp_path) -> None:
    y0 = np.array([tilted(e, 1.0) for e in (0.3, 0.9, 0.99)])
    straight = kf.Simulation(kf.Kepler(), y0, 0.01, method="logh4").step(400)
    halfway = kf.Simulation(kf.Kepler(), y0, 0.01, method="logh4").step(150)
    halfway.save(tmp_path / "logh.ckpt")
    resumed = kf.Simulation.load(tmp_path / "logh.ckpt").step(250)
    assert np.array_equal(resumed.state, straight.state) and np.array_equal(resumed.t, straight.t)


# --- every new method -----------------------------------------------------------------------


def _system_for(method: str) -> kf.Kepler:
    return kf.Kepler() if method == "kepler" else kf.Kepler(1.0, c=10.0)


@pytest.mark.parametrize("method", NEW_METHODS)
def test_compensated_summation_changes_a_result_by_round_off_only(method: str) -> None:
    # 10^4 steps, 10 orbits at e = 0.5. The invariants agree to round-off; the phase,
    # where round-off accumulates fastest (its error grows like the sum of the energy
    # errors), to a few 1e-12; each run is as close to the exact solution.
    system = _system_for(method)
    y0 = tilted(0.5, 2.0)
    dt = 2 * np.pi / 1000
    runs = [kf.integrate(system, y0, dt, 10**4, method=method, compensated=c) for c in (True, False)]
    compensated, plain = (r.final for r in runs)
    assert not np.array_equal(compensated, plain), "the compensation must be live"
    energies, momenta = system.energy(np.array([compensated, plain])), system.angular_momentum(np.array([compensated, plain]))
    assert abs(energies[0] / energies[1] - 1.0) < 1e-12
    assert np.linalg.norm(momenta[0] - momenta[1]) < 1e-12 * np.linalg.norm(momenta[1])
    assert np.linalg.norm(compensated[:3] - plain[:3]) < 1e-11 * np.linalg.norm(plain[:3])
    if method in system.time_transformed_methods:
        assert runs[0].t[-1] == pytest.approx(runs[1].t[-1], rel=1e-12)
    if system.c is None:
        exact = kf.propagate_kepler(1.0, y0, runs[0].t[-1])
        assert all(relative_position_error(r.final, exact) < 1e-11 for r in runs)


@pytest.mark.parametrize("method", NEW_METHODS)
# The captured orbits' last steps carry their energy far off: that warning is expected.
@pytest.mark.filterwarnings("ignore::keplerfast.EnergyDriftWarning")
def test_batch_equals_solo_bit_for_bit(method: str) -> None:
    system = _system_for(method)
    rng = np.random.default_rng(5)
    y0 = np.array([tilted(e, nu) for e, nu in zip(rng.uniform(0.0, 0.95, LANES + 3), rng.uniform(0, 6, LANES + 3))])
    dt = 0.02
    batch = kf.integrate(system, y0, dt, 300, method=method, save_every=37, monitor=True, threads=2)
    one_thread = kf.integrate(system, y0, dt, 300, method=method, save_every=37, monitor=True, threads=1)
    # Some of these orbits are captured by the relativistic term (c = 10, e near 0.95)
    # and stop: their later rows are NaN, in the batch as alone.
    assert np.array_equal(batch.y, one_thread.y, equal_nan=True) and np.array_equal(batch.t, one_thread.t)
    for i in (0, 1, LANES // 2, LANES - 1, LANES, LANES + 2):
        solo = kf.integrate(system, y0[i], dt, 300, method=method, save_every=37, monitor=True)
        assert np.array_equal(batch.y[i], solo.y, equal_nan=True), i
        assert np.array_equal(batch.t[i] if method in system.time_transformed_methods else batch.t, solo.t), i
        assert batch.max_energy_error[i] == solo.max_energy_error, i
