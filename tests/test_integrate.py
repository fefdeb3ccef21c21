"""The engine's contract: conservation, reversibility, backward
integration, saving, batch = solo bit for bit, Simulation = integrate."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import keplerfast as kf
from conftest import kepler_state, period

SYMPLECTIC = ["leapfrog", "yoshida4", "yoshida6", "yoshida8", "blanesmoan4", "blanesmoan6", "kahanli6", "kahanli8", "mclachlan8"]
ALL = SYMPLECTIC + ["rk4"]

bound_orbits = st.builds(
    kepler_state,
    gm=st.floats(0.5, 2.0),
    a=st.floats(0.5, 2.0),
    e=st.floats(0.0, 0.7),
    inclination=st.floats(0.0, np.pi),
    raan=st.floats(0.0, 2 * np.pi),
    arg_peri=st.floats(0.0, 2 * np.pi),
    true_anomaly=st.floats(0.0, 2 * np.pi),
)


def ecc_batch(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.array(
        [
            kepler_state(a=rng.uniform(0.7, 1.5), e=rng.uniform(0, 0.6), inclination=rng.uniform(0, np.pi),
                         raan=rng.uniform(0, 6.28), arg_peri=rng.uniform(0, 6.28), true_anomaly=rng.uniform(0, 6.28))
            for _ in range(n)
        ]
    )


@pytest.mark.parametrize("method", SYMPLECTIC)
@given(y0=bound_orbits)
def test_angular_momentum_is_conserved_to_round_off(method: str, y0: np.ndarray) -> None:
    # Kick and drift both conserve r × v exactly; only round-off remains.
    traj = kf.integrate(kf.Kepler(), y0, 0.01, 5000, method=method, save_every=500, monitor=True)
    assert np.max(traj.angular_momentum_error()) < 1e-12
    assert traj.max_angular_momentum_error < 1e-12


@pytest.mark.parametrize("method", SYMPLECTIC)
def test_energy_error_is_bounded_without_secular_growth(method: str) -> None:
    y0 = kepler_state(e=0.5)
    steps_per_period = 400
    traj = kf.integrate(kf.Kepler(), y0, period(1, 1) / steps_per_period, 200 * steps_per_period,
                        method=method, save_every=7)
    err = np.abs(traj.energy_error())
    early, late = err[: len(err) // 10].max(), err[-len(err) // 10 :].max()
    assert late < 1.5 * early + 1e-14, (early, late)


def test_rk4_energy_drifts_secularly() -> None:
    # The contrast that shows the test above can fail: a non-symplectic method drifts.
    y0 = kepler_state(e=0.5)
    traj = kf.integrate(kf.Kepler(), y0, period(1, 1) / 400, 80_000, method="rk4", save_every=7)
    err = np.abs(traj.energy_error())
    assert err[-len(err) // 10 :].max() > 5 * err[: len(err) // 10].max()


@pytest.mark.parametrize("method", SYMPLECTIC)
@given(y0=bound_orbits)
def test_time_reversibility(method: str, y0: np.ndarray) -> None:
    # Symmetric compositions: forward n steps, then n steps of −dt, is the identity up
    # to round-off (whatever the truncation error, which is far larger here).
    n, dt = 2000, 0.005
    there = kf.integrate(kf.Kepler(), y0, dt, n, method=method).final
    back = kf.integrate(kf.Kepler(), there, -dt, n, method=method).final
    assert np.max(np.abs(back - y0)) < 1e-10 * np.max(np.abs(y0))


@pytest.mark.parametrize("method", ALL)
def test_negative_dt_follows_the_exact_solution_backwards(method: str) -> None:
    y0 = kepler_state(e=0.3, inclination=0.4, true_anomaly=1.0)
    n, dt = 4000, -period(1, 1) / 1000
    final = kf.integrate(kf.Kepler(), y0, dt, n, method=method).final
    exact = kf.propagate_kepler(1.0, y0, n * dt)
    tol = {"leapfrog": 1e-3}.get(method, 1e-6)
    assert np.max(np.abs(final - exact)) < tol


@pytest.mark.parametrize("method", ALL)
@pytest.mark.parametrize("compensated", [True, False])
def test_batch_equals_solo_bit_for_bit(method: str, compensated: bool) -> None:
    batch = ecc_batch(37)
    together = kf.integrate(kf.Kepler(), batch, 0.003, 3000, method=method, save_every=1000,
                            compensated=compensated, monitor=True)
    for i in (0, 5, 31, 36):
        alone = kf.integrate(kf.Kepler(), batch[i], 0.003, 3000, method=method, save_every=1000,
                             compensated=compensated, monitor=True)
        assert np.array_equal(together.y[i], alone.y)
        assert np.array_equal(together.final[i], alone.final)
        assert together.max_energy_error[i] == alone.max_energy_error


@pytest.mark.parametrize("threads", [1, 2, 3])
def test_results_do_not_depend_on_thread_count_or_batch_shape(threads: int) -> None:
    batch = ecc_batch(70, seed=3)
    reference = kf.integrate(kf.Kepler(), batch, 0.01, 500, threads=1).final
    again = kf.integrate(kf.Kepler(), batch.reshape(7, 10, 6), 0.01, 500, threads=threads).final
    assert np.array_equal(again.reshape(70, 6), reference)


def test_save_every_keeps_steps_0_k_2k_and_the_final_state() -> None:
    y0 = kepler_state(e=0.2)
    traj = kf.integrate(kf.Kepler(), y0, 0.01, 1050, save_every=100)
    assert traj.y.shape == (12, 6)
    np.testing.assert_array_equal(traj.t, np.append(np.arange(11) * 100, 1050) * 0.01)
    assert np.array_equal(traj.y[0], y0)
    assert np.array_equal(traj.y[-1], traj.final)
    mid = kf.integrate(kf.Kepler(), y0, 0.01, 300).final
    assert np.array_equal(traj.y[3], mid)


def test_save_every_none_keeps_initial_and_final() -> None:
    y0 = kepler_state(e=0.2)
    traj = kf.integrate(kf.Kepler(), ecc_batch(3), 0.01, 100)
    assert traj.y.shape == (3, 2, 6) and traj.t.tolist() == [0.0, 1.0]
    zero = kf.integrate(kf.Kepler(), y0, 0.01, 0)
    assert zero.y.shape == (2, 6) and np.array_equal(zero.y[0], zero.y[1])
    assert zero.status == "ok"


def test_final_states_own_their_memory_and_statuses_keep_their_dtype() -> None:
    # The engine writes the last row in place and `final` is copied from it: the two
    # never alias, whichever way the last row was filled.
    for save_every in (None, 30, 25):
        traj = kf.integrate(kf.Kepler(), ecc_batch(40), 0.01, 100, save_every=save_every, threads=2)
        assert traj.final.flags.c_contiguous and not np.shares_memory(traj.final, traj.y)
        assert np.array_equal(traj.y[:, -1], traj.final)
        assert traj.status.dtype == np.array(kf._core.STATUS_NAMES).dtype
        assert (traj.status == "ok").all()


def test_a_stopped_orbit_keeps_its_last_regular_state_as_final() -> None:
    # A radial plunge: the orbit stops on its way to the centre.
    batch = np.array([kepler_state(e=0.2), [1.0, 0.0, 0.0, 0.0, 0.0, 0.0]] * 20)
    for save_every in (None, 50):
        traj = kf.integrate(kf.Kepler(collision_radius=1e-3), batch, 0.01, 200, save_every=save_every)
        stopped = traj.status != "ok"
        assert stopped[1::2].all() and not stopped[0::2].any()
        assert np.isnan(traj.y[stopped, -1]).all() and np.isfinite(traj.final).all()
        sim = kf.Simulation(kf.Kepler(collision_radius=1e-3), batch, 0.01, "yoshida4")
        sim.step(200)
        assert np.array_equal(sim.state, traj.final)


def test_energy_drift_check_counts_only_orbits_that_ended_ok() -> None:
    start = np.array([kepler_state(e=0.2)] * 3)
    end = start.copy()
    end[:, 3:] *= [[1.0], [1.5], [1.6]]  # orbits 1 and 2 gain energy, orbit 0 keeps it
    e0 = kf.Kepler().energy(start)
    relative = np.abs(kf.Kepler().energy(end) - e0) / np.abs(e0)
    params = kf.Kepler()._params()
    count, worst, worst_relative = kf._core.energy_drift("Kepler", params, start, end, np.array([True] * 3), 0.25, 1e-3)
    assert (count, worst, worst_relative) == (2, 2, relative[2])
    assert kf._core.energy_drift("Kepler", params, start, end, np.array([True, True, False]), 0.25, 1e-3)[:2] == (1, 1)
    # Rows of a strided view are read where they are.
    rows = np.stack([start, end], axis=1)
    assert kf._core.energy_drift("Kepler", params, rows[:, 0], rows[:, 1], np.array([True] * 3), 0.25, 1e-3)[0] == 2


def test_batch_shapes_and_status() -> None:
    traj = kf.integrate(kf.Kepler(), ecc_batch(6).reshape(2, 3, 6), 0.01, 250, save_every=100)
    assert traj.y.shape == (2, 3, 4, 6)
    assert traj.final.shape == (2, 3, 6)
    assert traj.status.shape == (2, 3) and (traj.status == "ok").all()
    assert traj.energy_error().shape == (2, 3, 4)
    assert traj.angular_momentum_error().shape == (2, 3, 4)


def test_simulation_steps_equal_one_integrate_call() -> None:
    batch = ecc_batch(9)
    sim = kf.Simulation(kf.Kepler(), batch, 0.002, method="yoshida6")
    for n in (1, 63, 64, 65, 500, 7):
        sim.step(n)
    assert sim.steps_done == 700 and sim.t == pytest.approx(1.4)
    once = kf.integrate(kf.Kepler(), batch, 0.002, 700, method="yoshida6").final
    assert np.array_equal(sim.state, once)


def test_monitor_sees_the_pericentre_peak_that_saved_states_miss() -> None:
    y0 = kepler_state(e=0.9, true_anomaly=np.pi)  # start at apocentre
    # Saved once a period, at apocentre, where a leapfrog's energy error is smallest.
    traj = kf.integrate(kf.Kepler(), y0, period(1, 1) / 2000, 2000 * 3, method="leapfrog",
                        save_every=2000, monitor=True)
    saved = np.abs(traj.energy_error()).max()
    assert traj.max_energy_error > 10 * saved


def test_trajectory_matches_the_exact_solution_at_saved_times() -> None:
    y0 = kepler_state(e=0.4, inclination=1.0, raan=2.0)
    traj = kf.integrate(kf.Kepler(), y0, period(1, 1) / 500, 5000, method="yoshida8", save_every=250)
    exact = kf.propagate_kepler(1.0, y0, traj.t)
    assert np.max(np.abs(traj.y - exact)) < 1e-9
