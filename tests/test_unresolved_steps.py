"""No step may turn a regular orbit into nonsense with status "ok": a radial orbit that
passes its pericentre passes through the centre (a collision, whatever the method and
step), and a step that changes the energy by more than the whole energy budget of its
ends stops as "energy-jump". Regular orbits are never stopped by either. Every method of
every system with a centre, over a grid of steps.

An energy that wanders over many steps, each within the per-step rule, is not stopped
but reported: `integrate` warns (`kf.EnergyDriftWarning`) when an orbit ends "ok" with
its energy more than a quarter of |E0| from its start."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import keplerfast as kf

DTS = [1e-4, 3e-4, 1e-3, 3e-3, 1e-2, 3e-2, 0.1]

#: Systems with a centre, each with a radial plunge from rest at separation 1 and a
#: bound orbit maker (a = 1, eccentricity e, starting at apocentre).
KEPLER_FAMILY = {
    "Kepler": kf.Kepler(),
    # Strong enough to matter at pericentre, weak enough that e = 0.99 is not captured
    # (with c = 10 its r^-3 term outweighs the centrifugal barrier there: a true plunge).
    "Kepler(c=100)": kf.Kepler(c=100.0),
    "TwoBody": kf.TwoBody(1.0, 1.0),
}


def _plunge(system: kf.System) -> np.ndarray:
    if isinstance(system, kf.TwoBody):
        return np.array([0.5, 0, 0, -0.5, 0, 0, 0, 0, 0, 0, 0, 0], dtype=float)
    return np.array([1.0, 0, 0, 0, 0, 0])


def _orbit(system: kf.System, e: float, tilt: float) -> np.ndarray:
    gm = system.G * system.total_mass if isinstance(system, kf.TwoBody) else system.gm
    ra = 1.0 + e
    va = np.sqrt(gm * (1.0 - e) / ra)
    r, v = np.array([ra, 0, 0]), np.array([0, va * np.cos(tilt), va * np.sin(tilt)])
    if isinstance(system, kf.TwoBody):
        return system.from_relative(np.zeros(3), np.zeros(3), r, v)
    return np.concatenate([r, v])


@pytest.mark.parametrize("method", [m for m in kf.Kepler(c=10.0).methods if m not in kf.Kepler(c=10.0).time_transformed_methods])
def test_a_captured_relativistic_orbit_never_ends_ok(method: str) -> None:
    # c = 10, e = 0.99: the relativistic term outweighs the centrifugal barrier at
    # pericentre and the orbit falls in, whatever the method makes of it. (A
    # time-transformed method takes physical steps ~ r³ there and approaches the capture
    # without reaching it: "ok" at a physical time short of it is the truth.)
    system = kf.Kepler(c=10.0)
    for dt in [1e-3, 1e-2]:
        traj = kf.integrate(system, _orbit(system, 0.99, 0.3), dt, int(round(20.0 / dt)), method=method)
        assert traj.status != "ok", (dt, traj.y[-1])


def _cases(system_name: str):
    system = KEPLER_FAMILY[system_name]
    return [(system_name, m) for m in system.methods]


ALL = [case for name in KEPLER_FAMILY for case in _cases(name)]


@pytest.mark.parametrize("system_name,method", ALL)
def test_a_radial_plunge_never_ends_ok(system_name: str, method: str) -> None:
    system = KEPLER_FAMILY[system_name]
    y0 = _plunge(system)
    # The fall from rest reaches the centre at t = pi / (2 sqrt(2 GM)) < 1.2.
    for dt in DTS:
        traj = kf.integrate(system, y0, dt, int(round(3.0 / dt)), method=method)
        assert traj.status != "ok", (method, dt, traj.y[-1])


@pytest.mark.parametrize("system_name,method", ALL)
def test_regular_orbits_are_never_stopped(system_name: str, method: str) -> None:
    system = KEPLER_FAMILY[system_name]
    # e up to 0.99 at steps that resolve the pericentre passage, q/v_q = (1-e)^1.5/sqrt(1+e).
    for e in [0.0, 0.5, 0.9, 0.99]:
        resolve = (1.0 - e) ** 1.5 / np.sqrt(1.0 + e)
        for fraction in [0.3, 0.1, 0.03]:
            dt = fraction * resolve
            y0 = np.stack([_orbit(system, e, tilt) for tilt in (0.0, 0.7)])
            steps = int(round(2.2 * 2 * np.pi / dt)) if dt > 1e-3 else 20_000
            traj = kf.integrate(system, y0, dt, steps, method=method)
            assert (np.asarray(traj.status) == "ok").all(), (e, dt, traj.status)


@pytest.mark.parametrize("method", kf.RadialKepler().methods)
def test_radial_kepler_falls_in_and_keeps_regular_orbits(method: str) -> None:
    system = kf.RadialKepler()
    for dt in DTS:
        traj = kf.integrate(system, [1.0, 0.0, 0.0, 0.0], dt, int(round(3.0 / dt)), method=method)
        assert traj.status != "ok", (dt, traj.y[-1])
    for e in [0.0, 0.5, 0.9]:
        # At apocentre r = 1 + e, h = sqrt(GM a (1 - e^2)).
        ra, h = 1.0 + e, np.sqrt(1.0 - e * e)
        dt = 0.1 * (1.0 - e) ** 1.5 / np.sqrt(1.0 + e)
        traj = kf.integrate(system, [ra, 0.0, 0.0, h / ra**2], dt, int(round(2.2 * 2 * np.pi / dt)), method=method)
        assert traj.status == "ok", (e, dt)


def test_pendulums_are_never_stopped_at_any_amplitude() -> None:
    for system, y0 in [
        (kf.SimplePendulum(), [[a, 0.0] for a in (0.1, 1.0, 3.0, np.pi - 1e-9)] + [[0.0, 20.0]]),
        (kf.SphericalPendulum(), [[a, 0.0, 0.0, w] for a in (0.1, 1.5, 3.1) for w in (0.0, 2.0)]),
    ]:
        for method in system.methods:
            # Steps that resolve the swing (sqrt(l/g) = 0.32); rk4 is unstable beyond.
            for dt in [1e-3, 1e-2, 3e-2]:
                traj = kf.integrate(system, y0, dt, 2000, method=method)
                assert (np.asarray(traj.status) == "ok").all(), (system, method, dt)


def test_an_energy_that_wanders_over_many_coarse_steps_is_reported() -> None:
    """yoshida4 at dt = 0.3 (about P/21) on e = 0.6: no single step jumps, but after
    2000 steps the bound orbit has become unbound (|dE/E0| ≈ 1.3). The circular orbit
    beside it is resolved at that step; the warning names the other one."""
    circular = np.array([1.0, 0, 0, 0, 1.0, 0])
    e = 0.6
    eccentric = np.array([1 - e, 0, 0, 0, np.sqrt((1 + e) / (1 - e)), 0])
    with pytest.warns(kf.EnergyDriftWarning, match=r"1 of 2 orbits .*worst: orbit 1, \|E - E0\|/\|E0\| = 1\.3"):
        traj = kf.integrate(kf.Kepler(), np.array([circular, eccentric]), 0.3, 2000, method="yoshida4")
    assert (traj.status == "ok").all()
    assert abs(traj.energy_error()[1, -1]) > 1.0


@pytest.mark.parametrize("method", ["yoshida4", "leapfrog", "kepler", "wh"])
def test_a_resolved_run_is_not_reported(method: str) -> None:
    e = 0.6
    y0 = np.array([1 - e, 0, 0, 0, np.sqrt((1 + e) / (1 - e)), 0])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        traj = kf.integrate(kf.Kepler(), y0, 2 * np.pi / 500, 5000, method=method)
    assert traj.status == "ok"


def test_a_system_without_a_centre_is_not_judged() -> None:
    """A pendulum's energy error is bounded by its swing: no energy budget, no warning,
    even at a step of a fifth of its period."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        traj = kf.integrate(kf.SimplePendulum(), np.array([3.0, 0.0]), 1.5, 2000, method="leapfrog")
    assert traj.status == "ok"


def test_the_report_comes_from_a_run_into_a_store_too(tmp_path) -> None:
    e = 0.6
    y0 = np.array([1 - e, 0, 0, 0, np.sqrt((1 + e) / (1 - e)), 0])
    with pytest.warns(kf.EnergyDriftWarning, match="1 of 1 orbits") as caught:
        kf.integrate(kf.Kepler(), y0, 0.3, 2000, method="yoshida4", save_every=100, out=tmp_path / "run.zarr")
    # It points at the caller's line, not inside keplerfast.
    assert all(w.filename == __file__ for w in caught)
