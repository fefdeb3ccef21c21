"""`propagate_kepler` on the lane solver: (state, time) pairs share the lanes, a bound
orbit's time is reduced modulo its period inside the lanes, and neither changes a row's
bits against the same pair alone."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import keplerfast as kf
from kepler_reference import flow

EPS = 2.0**-52


def states(seed: int, n: int, e_lo: float, e_hi: float) -> np.ndarray:
    rng = np.random.default_rng(seed)
    out = []
    for e in rng.uniform(e_lo, e_hi, n):
        a = 1.0 / (1.0 - e) if e < 1.0 else -1.0 / (e - 1.0)
        limit = math.pi if e < 1.0 else 0.9 * math.acos(-1.0 / e)
        out.append(kf.state_from_elements(1.0, a, e, rng.uniform(0, math.pi), rng.uniform(0, 2 * math.pi),
                                          rng.uniform(0, 2 * math.pi), rng.uniform(-limit, limit)))
    return np.array(out)


@pytest.mark.parametrize("e_lo,e_hi", [(0.0, 0.7), (0.9, 0.999), (1.0 - 1e-7, 1.0 + 1e-7), (1.1, 5.0)])
def test_every_pair_equals_the_pair_alone(e_lo: float, e_hi: float) -> None:
    """Rows of (states x times) calls, whatever the shapes that fill the lanes, are the
    rows of one state at one time, bit for bit: negative, long and zero times included."""
    y0 = states(3, 7, e_lo, e_hi)
    t = np.array([0.3, -2.0, 0.0, 150.7, -4000.1, 1e-9, 37.0])
    grid = kf.propagate_kepler(1.0, y0, t)
    one_state = np.array([kf.propagate_kepler(1.0, y, t) for y in y0])
    assert np.array_equal(grid, one_state)
    for i in (0, 4):
        for j in range(t.size):
            assert np.array_equal(grid[i, j], kf.propagate_kepler(1.0, y0[i], t[j]))


@settings(max_examples=40, deadline=None)
@given(e=st.floats(0.0, 0.95), periods=st.integers(1, 10**5), phase=st.floats(-0.5, 0.5),
       seed=st.integers(0, 2**32 - 1))
def test_whole_periods_come_back_to_the_state(e: float, periods: int, phase: float, seed: int) -> None:
    """k periods further on, a bound orbit is where it was, to the phase error of the
    period's rounding carried k times (about k ulp of a revolution)."""
    y0 = states(seed, 1, e, e)[0]
    period = float(kf.elements(1.0, y0).period)
    near = kf.propagate_kepler(1.0, y0, phase * period)
    far = kf.propagate_kepler(1.0, y0, phase * period + periods * period)
    speed = np.linalg.norm(y0[3:]) + 1.0 / math.sqrt(1.0 - e)
    # 2π k ulp of phase, as a distance: |v| P k eps, with margin for the eccentricity.
    bound = 64.0 * EPS * (1.0 + periods) * speed * period / (1.0 - e) + 1e-13
    assert np.linalg.norm(far[:3] - near[:3]) <= bound


def test_many_periods_match_the_reference_and_stay_reversible() -> None:
    y0 = states(9, 16, 0.0, 0.7)
    for t in (1000.37 * 2 * math.pi, -77.7 * 2 * math.pi):
        got = kf.propagate_kepler(1.0, y0, t)
        for y, g in zip(y0, got):
            ref = np.array(flow(1.0, y, t))
            n = abs(t) / float(kf.elements(1.0, y).period)
            assert np.linalg.norm(g[:3] - ref[:3]) <= (24.0 + 150.0 * n) * EPS * np.linalg.norm(ref[:3])
        back = kf.propagate_kepler(1.0, np.concatenate([y0[:, :3], -y0[:, 3:]], axis=1), -t)
        assert np.array_equal(got[:, :3], back[:, :3]) and np.array_equal(got[:, 3:], -back[:, 3:])


def test_a_drift_of_many_periods_is_propagate_kepler_bit_for_bit() -> None:
    """Steps longer than half a period stay in the lane form, for the integrators too."""
    y0 = states(12, 40, 0.0, 0.9)
    for dt in (0.6 * 2 * math.pi, 3.3 * 2 * math.pi, -250.1):
        step = kf.integrate(kf.Kepler(1.0), y0, dt, 1, method="kepler", compensated=False).final
        assert np.array_equal(step, kf.propagate_kepler(1.0, y0, dt))


def test_nan_rows_and_failures_are_per_state_in_a_grid() -> None:
    y0 = states(4, 5, 0.0, 0.7)
    y0[2, 4] = np.nan
    t = np.linspace(-30.0, 30.0, 9)
    got = kf.propagate_kepler(1.0, y0, t)
    assert np.isnan(got[2]).all() and np.isfinite(np.delete(got, 2, axis=0)).all()
    assert np.array_equal(np.delete(got, 2, axis=0), kf.propagate_kepler(1.0, np.delete(y0, 2, axis=0), t))
    y0[3, 1] = np.inf
    with pytest.raises(ValueError, match=r"y0: every value must be finite; found inf at index \(3, 1\)"):
        kf.propagate_kepler(1.0, y0, t)


def test_solver_iteration_counts_for_the_benchmarks() -> None:
    # The benchmarks' counts: short drifts converge in one correction, half periods in a
    # few, none handed to the scalar solver; a shape mismatch is refused.
    from keplerfast import _core

    y = kf.state_from_elements(1.0, 1.0, np.linspace(0.0, 0.7, 40), 0.3, 0.2, 0.1, np.linspace(-3, 3, 40))
    for period_fraction, most in [(1 / 137.3, 1), (0.5, 6)]:
        its, scalar = _core.kepler_solver_iterations(1.0, y, np.full(40, 2 * np.pi * period_fraction))
        assert its.shape == (40,) and scalar.shape == (40,)
        assert 1 <= its.min() and its.max() <= most and not scalar.any()
    with pytest.raises(ValueError, match="n times"):
        _core.kepler_solver_iterations(1.0, y, np.zeros(3))
