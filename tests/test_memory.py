"""Memory: the output size is checked before anything is allocated;
inputs are never modified in place; outputs never alias inputs (nor each other), so a
user who writes into a result cannot corrupt an input, a Simulation or another field."""

from __future__ import annotations

import hashlib
import time
import tracemalloc

import numpy as np
import pytest

import keplerfast as kf
from _reliability import batch_of, systems

CASES = systems(integrable=True)
KEPLER = next(c for c in CASES if c.cls_name == "Kepler")


def digest(a: np.ndarray) -> tuple:
    """Everything that identifies an array's contents and layout."""
    return (hashlib.sha256(np.ascontiguousarray(a).view(np.uint8)).hexdigest(), a.shape, a.strides, a.dtype,
            a.flags.writeable)


def layouts(base: np.ndarray) -> list[tuple[str, np.ndarray]]:
    """The input as numpy users hand it over: float64 C order (the one most likely to be
    used in place), Fortran order, a strided view, float32, read-only."""
    strided = np.zeros((2 * base.shape[0],) + base.shape[1:])
    strided[::2] = base
    ro = base.copy()
    ro.setflags(write=False)
    return [
        ("c", base.copy()),
        ("fortran", np.asfortranarray(base)),
        ("strided", strided[::2]),
        ("float32", base.astype(np.float32)),
        ("readonly", ro),
    ]


def _outputs(x) -> list[np.ndarray]:
    if isinstance(x, np.ndarray):
        return [x]
    if isinstance(x, tuple):
        return [a for v in x for a in _outputs(v)]
    if hasattr(x, "__dataclass_fields__"):
        return [a for f in x.__dataclass_fields__ for a in _outputs(getattr(x, f))]
    return []


def assert_untouched_and_unaliased(inputs: list[np.ndarray], call) -> list[np.ndarray]:
    before = [digest(a) for a in inputs]
    with np.errstate(all="ignore"):
        result = call()
    assert [digest(a) for a in inputs] == before, "an input was modified in place"
    outs = _outputs(result)
    assert outs, "no array came back"
    for o in outs:
        for a in inputs:
            assert not np.shares_memory(o, a), "an output aliases an input"
    return outs


# ------------------------------------------------------------------------------------
# The output size check comes first
# ------------------------------------------------------------------------------------


def test_output_check_before_allocating() -> None:
    """A request of 4.8 GB with a 1 MB limit: refused with no allocation near that size."""
    y = batch_of(KEPLER, 100)
    tracemalloc.start()
    try:
        with pytest.raises(ValueError, match="max_output_bytes"):
            kf.integrate(kf.Kepler(), y, 1e-3, 10**6, save_every=1, max_output_bytes=10**6)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 10**6


def test_output_is_allocated_once_at_its_size() -> None:
    y = batch_of(KEPLER, 50)
    need = 50 * (2000 // 10 + 1) * 6 * 8
    tracemalloc.start()
    try:
        tr = kf.integrate(kf.Kepler(), y, 1e-3, 2000, save_every=10)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert tr.y.nbytes == need
    assert peak < 1.5 * need + (1 << 20)


def test_memory_does_not_grow_with_steps() -> None:
    """save_every=None keeps two states, whatever the number of steps."""
    y = batch_of(KEPLER, 40)
    peaks = []
    for steps in (100, 100_000):
        tracemalloc.start()
        try:
            kf.integrate(kf.Kepler(), y, 1e-3, steps, method="leapfrog")
            peaks.append(tracemalloc.get_traced_memory()[1])
        finally:
            tracemalloc.stop()
    assert peaks[1] < peaks[0] + (256 << 10)


# ------------------------------------------------------------------------------------
# integrate, Simulation, Trajectory
# ------------------------------------------------------------------------------------


@pytest.mark.parametrize("case", CASES, ids=lambda c: c.id)
@pytest.mark.parametrize("layout", ["c", "fortran", "strided", "float32", "readonly"])
@pytest.mark.parametrize("save_every", [None, 1, 4])
def test_integrate_inputs_untouched_outputs_fresh(case, layout, save_every) -> None:
    y = dict(layouts(batch_of(case, 5)))[layout]
    outs = assert_untouched_and_unaliased(
        [y], lambda: kf.integrate(case.make(), y, 1e-3, 9, method="leapfrog", save_every=save_every))
    tr = kf.integrate(case.make(), y, 1e-3, 9, method="leapfrog", save_every=save_every)
    assert not np.shares_memory(tr.final, tr.y)
    assert not np.shares_memory(tr.t, tr.y)
    assert len(outs) >= 3


@pytest.mark.parametrize("case", CASES, ids=lambda c: c.id)
def test_lone_state_inputs_untouched(case) -> None:
    y = np.array(case.state)
    assert_untouched_and_unaliased([y], lambda: kf.integrate(case.make(), y, 1e-3, 5))


@pytest.mark.parametrize("case", CASES, ids=lambda c: c.id)
@pytest.mark.parametrize("layout", ["c", "fortran", "strided", "readonly"])
def test_simulation_holds_its_own_copy(case, layout) -> None:
    y = dict(layouts(batch_of(case, 4)))[layout]
    before = digest(y)
    sim = kf.Simulation(case.make(), y, 1e-3, method="leapfrog")
    ref = kf.integrate(case.make(), batch_of(case, 4), 1e-3, 6, method="leapfrog")
    if y.flags.writeable:
        y[...] = 123.0  # the caller reuses its buffer: the simulation must not notice
    sim.step(6)
    assert np.array_equal(sim.state, ref.final)
    if not y.flags.writeable:
        assert digest(y) == before


@pytest.mark.parametrize("case", CASES, ids=lambda c: c.id)
def test_simulation_state_is_a_fresh_array(case) -> None:
    y = batch_of(case, 3)
    sim = kf.Simulation(case.make(), y, 1e-3)
    sim.step(4)
    a = sim.state
    b = sim.state
    assert np.array_equal(a, b) and not np.shares_memory(a, b) and not np.shares_memory(a, y)
    a[...] = np.nan  # writing into the result changes nothing inside
    assert np.array_equal(sim.state, b)
    sim.step(1)
    assert np.array_equal(a, np.full_like(a, np.nan), equal_nan=True)  # and the engine never writes into it


def test_trajectory_fields_are_independent() -> None:
    y = batch_of(KEPLER, 6)
    tr = kf.integrate(kf.Kepler(), y, 1e-3, 20, save_every=5, monitor=True)
    fields = {"t": tr.t, "y": tr.y, "final": tr.final, "stop_step": np.asarray(tr.stop_step),
              "max_energy_error": tr.max_energy_error, "max_angular_momentum_error": tr.max_angular_momentum_error}
    names = list(fields)
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            assert not np.shares_memory(fields[a], fields[b]), f"Trajectory.{a} aliases Trajectory.{b}"
    before = digest(tr.y)
    with np.errstate(all="ignore"):
        tr.energy_error()
        tr.angular_momentum_error()
    assert digest(tr.y) == before


# ------------------------------------------------------------------------------------
# Quantities and analytic tools
# ------------------------------------------------------------------------------------


def _quantity_calls():
    out = []
    for case in CASES:
        sys_ = case.make()
        for name in ("energy", "angular_momentum", "p_phi", "momentum", "to_relative"):
            if callable(getattr(sys_, name, None)):
                out.append(pytest.param(case, name, id=f"{case.id}-{name}"))
    return out


@pytest.mark.parametrize("case,name", _quantity_calls())
@pytest.mark.parametrize("layout", ["c", "fortran", "strided", "float32", "readonly"])
def test_quantities_inputs_untouched_outputs_fresh(case, name, layout) -> None:
    y = dict(layouts(batch_of(case, 4)))[layout]
    fn = getattr(case.make(), name)
    assert_untouched_and_unaliased([y], lambda: fn(y))


def test_from_relative_untouched_and_fresh() -> None:
    tb = next(c for c in CASES if c.cls_name == "TwoBody")
    parts = [np.random.default_rng(k).normal(size=(3, 3)) for k in range(4)]
    assert_untouched_and_unaliased(parts, lambda: tb.make().from_relative(*parts))


@pytest.mark.parametrize("layout", ["c", "fortran", "strided", "float32", "readonly"])
def test_elements_inputs_untouched_outputs_fresh(layout) -> None:
    y = dict(layouts(batch_of(KEPLER, 5)))[layout]
    outs = assert_untouched_and_unaliased([y], lambda: kf.elements(1.0, y))
    assert len(outs) == 12


@pytest.mark.parametrize("layout", ["c", "fortran", "strided", "float32", "readonly"])
@pytest.mark.parametrize("times", ["scalar", "array", "reversed"])
def test_propagate_kepler_inputs_untouched_outputs_fresh(layout, times) -> None:
    y = dict(layouts(batch_of(KEPLER, 5)))[layout]
    t = {"scalar": np.float64(0.7), "array": np.linspace(0.0, 3.0, 4), "reversed": np.linspace(0.0, 3.0, 4)[::-1]}[times]
    assert_untouched_and_unaliased([y, np.asarray(t)], lambda: kf.propagate_kepler(1.0, y, t))


def test_propagate_kepler_at_time_zero_is_a_copy() -> None:
    """t = 0 returns the input's values — in a new array."""
    y = batch_of(KEPLER, 3)
    out = kf.propagate_kepler(1.0, y, 0.0)
    assert np.array_equal(out, y) and not np.shares_memory(out, y)


@pytest.mark.parametrize(
    "call",
    [
        lambda a: kf.areal_velocity(a),
        lambda a: kf.kepler_period(1.0, a[:, 0]),
        lambda a: kf.orbit_radius(a[:, 0], a[:, 1] * 0.1, a[:, 2]),
        lambda a: kf.state_from_elements(1.0, np.abs(a[:, 0]) + 1.0, np.abs(a[:, 1]) * 0.1, a[:, 2]),
    ],
    ids=["areal_velocity", "kepler_period", "orbit_radius", "state_from_elements"],
)
@pytest.mark.parametrize("layout", ["c", "fortran", "strided", "readonly"])
def test_analytic_inputs_untouched_outputs_fresh(call, layout) -> None:
    y = dict(layouts(batch_of(KEPLER, 5)))[layout]
    assert_untouched_and_unaliased([y], lambda: call(y))


def test_pendulum_tools_inputs_untouched_outputs_fresh() -> None:
    length = np.array([1.0, 2.0, 0.5])
    g = np.array([9.81, 9.81, 1.0])
    amp = np.array([0.1, 1.0, 3.0])
    assert_untouched_and_unaliased([length, g, amp], lambda: kf.pendulum_period(length, g, amp))
    assert_untouched_and_unaliased([length, g], lambda: kf.small_angle_period(length, g))
    theta = np.array([0.2, 0.5, 1.2])
    assert_untouched_and_unaliased([length, g, theta], lambda: tuple(kf.conical_pendulum(length, g, theta)))
