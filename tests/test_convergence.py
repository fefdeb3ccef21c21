"""Every method's order of convergence, measured against the exact Kepler solution
(a broken composition still "runs"; only its order gives it away)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import keplerfast as kf
from conftest import kepler_state, period

#: (method, steps per period at e = 0 for the coarser of two runs): where each method's
#: error is in its asymptotic regime, well above round-off. The expected order is the
#: core's, from `method_orders`.
STEPS = [
    ("leapfrog", 1000),
    ("yoshida4", 200),
    ("yoshida6", 100),
    ("yoshida8", 100),
    ("blanesmoan4", 400),
    ("blanesmoan6", 50),
    ("kahanli6", 100),
    ("kahanli8", 50),
    ("mclachlan8", 50),
    ("rk4", 800),  # its fifth-order term fades slowly on eccentric orbits
]
ORDERS = kf.Kepler().method_orders

# Methods whose order is measured in their own test module (name: module).
ORDER_TESTED_ELSEWHERE: set[str] = {
    # test_long_horizon.py: "kepler" is exact (no order); the Wisdom–Holman family's
    # order is in the perturbation (Kepler with c); the logh family's step is in a
    # transformed time.
    "kepler", "wh", "wh4", "wh6", "logh", "logh4",
}

orbits = st.fixed_dictionaries(
    {
        "gm": st.floats(0.5, 4.0),
        "a": st.floats(0.5, 3.0),
        "e": st.floats(0.0, 0.5),
        "inclination": st.floats(0.0, np.pi),
        "raan": st.floats(0.0, 2 * np.pi),
        "arg_peri": st.floats(0.0, 2 * np.pi),
        "true_anomaly": st.floats(0.0, 2 * np.pi),
    }
)


def measured_order(method: str, steps: int, orbit: dict[str, float]) -> float:
    gm, a = orbit["gm"], orbit["a"]
    y0 = kepler_state(**orbit)
    t_end = period(gm, a)
    exact = kf.propagate_kepler(gm, y0, t_end)
    errors = []
    for n in (steps, 2 * steps):
        final = kf.integrate(kf.Kepler(gm=gm), y0, t_end / n, n, method=method).final
        errors.append(np.linalg.norm(final[:3] - exact[:3]) / a)
    return float(np.log2(errors[0] / errors[1]))


@pytest.mark.parametrize("method,steps", STEPS)
@given(orbit=orbits)
def test_order_of_convergence(method: str, steps: int, orbit: dict[str, float]) -> None:
    # Pericentre passages need finer steps as e grows; scale like the pericentre time.
    n = int(steps * (1.0 - orbit["e"]) ** -1.5)
    assert measured_order(method, n, orbit) == pytest.approx(ORDERS[method], abs=0.35)


def test_every_method_of_kepler_has_its_order_checked() -> None:
    # A method joins the list only with a row in STEPS (or its own order test).
    unchecked = set(kf.Kepler().methods) - {m for m, _ in STEPS} - ORDER_TESTED_ELSEWHERE
    assert not unchecked, f"methods without an order-of-convergence test: {sorted(unchecked)}"
