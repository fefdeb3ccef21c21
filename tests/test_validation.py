"""Hostile input: every bad input the documented errors name raises
ValueError (TypeError for a wrong type) before any work starts, with a message naming
the parameter, the value and what is allowed. One test per case."""

from __future__ import annotations

import math
import time
import tracemalloc
import types

import numpy as np
import pytest

import keplerfast as kf
import keplerfast._plan as kf_plan
from _reliability import SystemCase, systems, value_in

NAN, INF = math.nan, math.inf
KEPLER_STATE = np.array([1.0, 0.0, 0.0, 0.0, 1.2, 0.0])
#: The methods every system has; every one must be listed when a method name is unknown (and so
#: must every other method the system has: see test_unknown_method_lists_the_systems_methods).
VALID_METHODS = ("leapfrog", "yoshida4", "yoshida6", "yoshida8", "rk4")

# --------------------------------------------------------------------------------------
# Coverage guard: a public name nobody tests fails here.
# --------------------------------------------------------------------------------------

#: Every public name the reliability tests exercise (validation, faults, fuzz, memory,
#: concurrency).
COVERED = {
    "Kepler", "RadialKepler", "SimplePendulum", "SphericalPendulum", "TwoBody",
    "Simulation", "integrate", "elements", "propagate_kepler", "kepler_period",
    "orbit_radius", "areal_velocity", "pendulum_period", "small_angle_period",
    "conical_pendulum", "resume", "state_from_elements", "open",
    "Event",  # its bad specifications: tests/test_events.py
}
#: Public names that take no user input of their own.
NO_INPUT = {
    "System", "Trajectory", "Elements", "ConicalPendulum", "CheckpointError", "CheckpointBusyError", "simd_level",
    "__version__", "Events", "EnergyDriftWarning",
}


def test_every_public_name_is_covered() -> None:
    missing = sorted(set(kf.__all__) - COVERED - NO_INPUT)
    assert not missing, f"public names without hostile-input tests: {missing}"


# --------------------------------------------------------------------------------------
# Helpers
# --------------------------------------------------------------------------------------


def raises(exc: type[Exception], *names: str, value: object = None, check_value: bool = True):
    """pytest.raises that also checks the message names each of `names` (and the value)."""

    class _Check:
        def __enter__(self):
            self._ctx = pytest.raises(exc)
            self._info = self._ctx.__enter__()
            return self._info

        def __exit__(self, *a):
            out = self._ctx.__exit__(*a)
            msg = str(self._info.value)
            for n in names:
                assert n in msg, f"message does not name {n!r}: {msg!r}"
            if check_value and value is not None:
                assert value_in(msg, value), f"message does not show the value {value!r}: {msg!r}"
            return out

    return _Check()


class _NoWorkEngine:
    """Wraps the core's Engine; any advance is a failure of 'validate before work'."""

    def __init__(self, *args, **kwargs):
        self._inner = kf._core.Engine(*args, **kwargs)

    def advance(self, *a, **k):
        raise AssertionError("the engine was advanced before the input was validated")

    def __getattr__(self, name):
        return getattr(self._inner, name)


@pytest.fixture
def no_work(monkeypatch):
    """Any step of the engine fails the test: validation must come first."""
    fake = types.SimpleNamespace(**{k: getattr(kf._core, k) for k in dir(kf._core) if not k.startswith("__")})
    fake.Engine = _NoWorkEngine
    monkeypatch.setattr(kf_plan, "_core", fake)


def _param_cases():
    """(case, param, bad value, expected exception) for every system's parameters."""
    out = []
    bad_value = [0.0, -1.0, -0.0, NAN, INF, -INF, 1e-320 * -1]
    bad_type = [True, np.bool_(False), "1.0", 1j, [1.0]]
    for case in systems():
        for p in case.positive:
            out += [(case, p, v, ValueError) for v in bad_value]
            out += [(case, p, v, TypeError) for v in bad_type + [None]]
        for p in case.optional_positive:
            out += [(case, p, v, ValueError) for v in bad_value]
            out += [(case, p, v, TypeError) for v in bad_type]
        for p in case.finite:
            out += [(case, p, v, ValueError) for v in (NAN, INF, -INF)]
            out += [(case, p, v, TypeError) for v in bad_type + [None]]
        for p in case.non_negative:
            out += [(case, p, v, ValueError) for v in (-1.0, -1e-300, NAN, INF, -INF)]
            out += [(case, p, v, TypeError) for v in bad_type + [None]]
    return out


def _pid(x):
    if isinstance(x, SystemCase):
        return x.id
    if isinstance(x, type):
        return x.__name__
    return repr(x)


# --------------------------------------------------------------------------------------
# System parameters
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("case,param,value,exc", _param_cases(), ids=_pid)
def test_system_parameter_rejected(case: SystemCase, param: str, value, exc) -> None:
    with raises(exc, param, value=value, check_value=not isinstance(value, list)):
        case.make(**{param: value})


def _allowed_cases():
    out = []
    for case in systems():
        for p in case.finite:  # g may be zero or negative
            out += [(case, p, 0.0), (case, p, -9.81), (case, p, np.float32(3.0)), (case, p, 2)]
        for p in case.positive:
            out += [(case, p, np.float64(2.5)), (case, p, 3), (case, p, np.int64(2))]
        for p in case.non_negative:
            out += [(case, p, 0.0), (case, p, 0.01)]
    return out


@pytest.mark.parametrize("case,param,value", _allowed_cases(), ids=_pid)
def test_system_parameter_accepted(case: SystemCase, param: str, value) -> None:
    sys_ = case.make(**{param: value})
    got = getattr(sys_, param)
    assert isinstance(got, float) and got == float(value)
    e = sys_.energy(np.array(case.state))
    assert np.shape(e) == () and np.isfinite(e)


@pytest.mark.parametrize("case", systems(), ids=_pid)
def test_system_message_says_what_is_allowed(case: SystemCase) -> None:
    for p in case.positive:
        with pytest.raises(ValueError, match="positive"):
            case.make(**{p: -2.0})
    for p in case.finite:
        with pytest.raises(ValueError, match="finite"):
            case.make(**{p: NAN})


# --------------------------------------------------------------------------------------
# integrate / Simulation: states
# --------------------------------------------------------------------------------------


def _bad_state_cases():
    out = []
    for case in systems():
        d = len(case.state)
        good = np.array(case.state)
        for bad in (NAN, INF, -INF):
            for where in (0, d - 1):
                y = good.copy()
                y[where] = bad
                out.append((case, y, ValueError, "y0", "finite"))
            batch = np.array([good, good, good])
            batch[1, d // 2] = bad
            out.append((case, batch, ValueError, "y0", "finite"))
        for shape in ((d - 1,), (d + 1,), (3, d + 1), (d, 1), (2, d, d + 2)):
            out.append((case, np.ones(shape), ValueError, "y0", str(d)))
        out.append((case, np.float64(1.0), ValueError, "y0", str(d)))
        out.append((case, np.ones((0, d)), ValueError, "y0", "empty"))
        out.append((case, np.ones((3, 0, d)), ValueError, "y0", "empty"))
        out.append((case, good.astype(complex), TypeError, "y0", "real"))
        out.append((case, good.astype(bool), TypeError, "y0", "real"))
        out.append((case, good.astype(str), TypeError, "y0", "real"))
        out.append((case, good.astype(object), TypeError, "y0", "real"))
        out.append((case, "abc", TypeError, "y0", "real"))
        out.append((case, None, TypeError, "y0", "real"))
    return out


@pytest.mark.parametrize("case,y0,exc,name,allowed", _bad_state_cases(), ids=_pid)
def test_integrate_bad_state(no_work, case, y0, exc, name, allowed) -> None:
    with raises(exc, name, allowed):
        kf.integrate(case.make(), y0, 1e-3, 10**12)


@pytest.mark.parametrize("case,y0,exc,name,allowed", _bad_state_cases(), ids=_pid)
def test_simulation_bad_state(no_work, case, y0, exc, name, allowed) -> None:
    with raises(exc, name, allowed):
        kf.Simulation(case.make(), y0, 1e-3)


def test_nonfinite_state_message_shows_value_and_index(no_work) -> None:
    y = np.tile(KEPLER_STATE, (4, 1))
    y[2, 4] = -INF
    with raises(ValueError, "y0", "-inf", "(2, 4)"):
        kf.integrate(kf.Kepler(), y, 1e-3, 10)


def test_ragged_state_rejected(no_work) -> None:
    with pytest.raises((TypeError, ValueError), match="y0"):
        kf.integrate(kf.Kepler(), [[1, 0, 0, 0, 1, 0], [1, 0]], 1e-3, 10)


# --------------------------------------------------------------------------------------
# integrate / Simulation: scalars
# --------------------------------------------------------------------------------------

BAD_DT = [
    (0.0, ValueError), (-0.0, ValueError), (NAN, ValueError), (INF, ValueError), (-INF, ValueError),
    (True, TypeError), (np.bool_(True), TypeError), ("0.01", TypeError), (None, TypeError),
    (1e-3 + 0j, TypeError), (np.array([1e-3]), TypeError),
]


@pytest.mark.parametrize("dt,exc", BAD_DT, ids=_pid)
def test_integrate_bad_dt(no_work, dt, exc) -> None:
    with raises(exc, "dt", value=dt, check_value=not isinstance(dt, np.ndarray)):
        kf.integrate(kf.Kepler(), KEPLER_STATE, dt, 10**12)


@pytest.mark.parametrize("dt,exc", BAD_DT, ids=_pid)
def test_simulation_bad_dt(no_work, dt, exc) -> None:
    with raises(exc, "dt", value=dt, check_value=not isinstance(dt, np.ndarray)):
        kf.Simulation(kf.Kepler(), KEPLER_STATE, dt)


BAD_STEPS = [
    (-1, ValueError), (-(10**20), ValueError), (np.int64(-5), ValueError), (2**64, ValueError),
    (10**30, ValueError), (10.0, TypeError), (2.5, TypeError), (True, TypeError),
    ("10", TypeError), (None, TypeError), (np.float64(3.0), TypeError),
]


@pytest.mark.parametrize("steps,exc", BAD_STEPS, ids=_pid)
def test_integrate_bad_steps(no_work, steps, exc) -> None:
    with raises(exc, "steps", value=steps):
        kf.integrate(kf.Kepler(), KEPLER_STATE, 1e-3, steps)


@pytest.mark.parametrize("n,exc", BAD_STEPS, ids=_pid)
def test_simulation_step_bad_count(n, exc) -> None:
    sim = kf.Simulation(kf.Kepler(), KEPLER_STATE, 1e-3)
    sim.step(3)
    before = sim.state
    with raises(exc, "n", value=n):
        sim.step(n)
    assert sim.steps_done == 3
    assert np.array_equal(sim.state, before)


@pytest.mark.parametrize(
    "k,exc",
    [(0, ValueError), (-1, ValueError), (np.int32(0), ValueError), (1.0, TypeError),
     (True, TypeError), ("2", TypeError), (2.5, TypeError)],
    ids=_pid,
)
def test_integrate_bad_save_every(no_work, k, exc) -> None:
    with raises(exc, "save_every", value=k):
        kf.integrate(kf.Kepler(), KEPLER_STATE, 1e-3, 10**12, save_every=k)


def test_integrate_save_every_beyond_the_run_keeps_initial_and_final() -> None:
    ref = kf.integrate(kf.Kepler(), KEPLER_STATE, 1e-3, 10)
    for k in (11, 2**40, 2**63 - 1):
        tr = kf.integrate(kf.Kepler(), KEPLER_STATE, 1e-3, 10, save_every=k)
        assert np.array_equal(tr.y, ref.y) and np.array_equal(tr.t, ref.t)


@pytest.mark.parametrize("k", [2**63, 2**64, 2**70])
def test_integrate_save_every_beyond_64_bits(no_work, k) -> None:
    """Not an OverflowError from the bindings: a ValueError naming save_every."""
    with raises(ValueError, "save_every", value=k):
        kf.integrate(kf.Kepler(), KEPLER_STATE, 1e-3, 10, save_every=k)


BAD_METHODS = ["euler", "", "Yoshida4", "LEAPFROG", "rk45", "yoshida4 ", "leapfrog\x00"]


@pytest.mark.parametrize("method", BAD_METHODS)
def test_integrate_unknown_method_lists_valid(no_work, method) -> None:
    with raises(ValueError, "method", *VALID_METHODS, value=method):
        kf.integrate(kf.Kepler(), KEPLER_STATE, 1e-3, 10**12, method=method)


@pytest.mark.parametrize("method", BAD_METHODS)
def test_simulation_unknown_method_lists_valid(no_work, method) -> None:
    with raises(ValueError, "method", *VALID_METHODS, value=method):
        kf.Simulation(kf.Kepler(), KEPLER_STATE, 1e-3, method=method)


@pytest.mark.parametrize("case", systems(), ids=_pid)
def test_unknown_method_lists_the_systems_methods(no_work, case) -> None:
    valid = case.make().methods
    assert valid and all(isinstance(m, str) for m in valid)
    with raises(ValueError, "method", *valid):
        kf.integrate(case.make(), np.array(case.state), 1e-3, 10**12, method="no-such-method")


@pytest.mark.parametrize("method", [4, None, b"leapfrog", ["leapfrog"], kf.integrate], ids=_pid)
def test_integrate_method_of_wrong_type(no_work, method) -> None:
    with raises(TypeError, "method"):
        kf.integrate(kf.Kepler(), KEPLER_STATE, 1e-3, 10**12, method=method)


@pytest.mark.parametrize(
    "threads,exc",
    [(0, ValueError), (-1, ValueError), (2**64, ValueError), (1.5, TypeError), (True, TypeError),
     ("2", TypeError), (2.0, TypeError)],
    ids=_pid,
)
def test_integrate_bad_threads(no_work, threads, exc) -> None:
    with raises(exc, "threads", value=threads):
        kf.integrate(kf.Kepler(), np.tile(KEPLER_STATE, (40, 1)), 1e-3, 10**12, threads=threads)


@pytest.mark.parametrize("threads,exc", [(0, ValueError), (-3, ValueError), (1.0, TypeError)], ids=_pid)
def test_simulation_step_bad_threads(threads, exc) -> None:
    sim = kf.Simulation(kf.Kepler(), np.tile(KEPLER_STATE, (40, 1)), 1e-3)
    with raises(exc, "threads", value=threads):
        sim.step(10, threads=threads)
    assert sim.steps_done == 0


@pytest.mark.parametrize("threads", [2**20, 2**40])
def test_absurd_thread_count_is_harmless(threads) -> None:
    """More threads than can exist neither crashes nor changes a result."""
    y = np.tile(KEPLER_STATE, (40, 1))
    ref = kf.integrate(kf.Kepler(), y, 1e-3, 50, threads=1)
    got = kf.integrate(kf.Kepler(), y, 1e-3, 50, threads=threads)
    assert np.array_equal(got.y, ref.y)


@pytest.mark.parametrize(
    "system",
    [None, "Kepler", kf.Kepler, 1.0, types.SimpleNamespace(dim=6, name="Kepler")],
    ids=_pid,
)
def test_integrate_not_a_system(no_work, system) -> None:
    with raises(TypeError, "system"):
        kf.integrate(system, KEPLER_STATE, 1e-3, 10**12)


# --------------------------------------------------------------------------------------
# The output size limit
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "n,steps,k",
    [(1, 10**12, 1), (1000, 10**9, 1), (10**4, 10**6, 3), (1, 2**62, 1)],
    ids=_pid,
)
def test_absurd_output_rejected_at_once(no_work, n, steps, k) -> None:
    """10^12 saved states: refused at once, before any allocation, by the default limit."""
    y = np.broadcast_to(KEPLER_STATE, (n, 6))
    rows = steps // k + 1 + (1 if steps % k else 0)
    need = n * rows * 6 * 8
    tracemalloc.start()
    try:
        with pytest.raises(ValueError) as info:
            kf.integrate(kf.Kepler(), y, 1e-3, steps, save_every=k)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    msg = str(info.value)
    assert f"{need:,}" in msg or str(need) in msg, msg
    assert "bytes" in msg and "save_every" in msg and "max_output_bytes" in msg
    assert peak < 64 * n * 6 * 8 + (1 << 20)  # the inputs' copies, never the output


@pytest.mark.parametrize("limit", [0, 1, 100, 6 * 8 * 3 - 1])
def test_max_output_bytes_limit(no_work, limit) -> None:
    need = 1 * 3 * 6 * 8  # steps 10, save_every 5: rows 0, 5, 10
    with raises(ValueError, "max_output_bytes", "save_every", f"{need}"):
        kf.integrate(kf.Kepler(), KEPLER_STATE, 1e-3, 10, save_every=5, max_output_bytes=limit)


def test_max_output_bytes_counts_the_whole_call_and_is_inclusive() -> None:
    """The limit covers everything the call holds (the engine too, not only the output
    rows), and a limit of exactly that much is enough."""
    from keplerfast import _plan

    setup = _plan.setup(kf.Kepler(), "yoshida4", 1e-3, True, False)
    need = _plan.RunPlan.make(10, 5).footprint(setup, KEPLER_STATE).total
    assert need > 1 * 3 * 6 * 8
    tr = kf.integrate(kf.Kepler(), KEPLER_STATE, 1e-3, 10, save_every=5, max_output_bytes=need)
    assert tr.y.nbytes == 1 * 3 * 6 * 8
    with raises(ValueError, "max_output_bytes", f"{need - 1:,}"):
        kf.integrate(kf.Kepler(), KEPLER_STATE, 1e-3, 10, save_every=5, max_output_bytes=need - 1)


@pytest.mark.parametrize(
    "limit,exc", [(-1, ValueError), (1.5e9, TypeError), (True, TypeError), ("1e9", TypeError)], ids=_pid
)
def test_max_output_bytes_bad(no_work, limit, exc) -> None:
    with raises(exc, "max_output_bytes", value=limit):
        kf.integrate(kf.Kepler(), KEPLER_STATE, 1e-3, 10, max_output_bytes=limit)


def test_large_override_is_honoured_not_crashing() -> None:
    """A limit above the machine's memory lets numpy refuse (MemoryError), not crash."""
    with pytest.raises((MemoryError, ValueError)):
        kf.integrate(kf.Kepler(), KEPLER_STATE, 1e-3, 10**15, save_every=1, max_output_bytes=2**80)


# --------------------------------------------------------------------------------------
# Quantity functions of the systems
# --------------------------------------------------------------------------------------


def _quantity_names(case: SystemCase) -> list[str]:
    sys_ = case.make()
    names = ["energy"]
    for n in ("angular_momentum", "p_phi", "momentum", "to_relative"):
        if callable(getattr(sys_, n, None)):
            names.append(n)
    return names


def _quantity_cases():
    out = []
    for case in systems(integrable=True):
        d = len(case.state)
        for q in _quantity_names(case):
            for bad, exc in (
                (np.ones(d + 1), ValueError), (np.ones((2, d - 1)), ValueError), (np.float64(1.0), ValueError),
                (np.ones(d, dtype=complex), TypeError), (np.ones(d, dtype=bool), TypeError),
                ("x" * d, TypeError), (np.array(["1"] * d), TypeError), (None, TypeError),
            ):
                out.append((case, q, bad, exc))
    return out


@pytest.mark.parametrize("case,quantity,y,exc", _quantity_cases(), ids=_pid)
def test_quantity_bad_input(case, quantity, y, exc) -> None:
    with raises(exc, "y"):
        getattr(case.make(), quantity)(y)


@pytest.mark.parametrize("case", systems(integrable=True), ids=_pid)
def test_quantity_of_non_finite_state_is_nan_not_an_error(case) -> None:
    """Trajectories of stopped orbits carry NaN rows; their energies are NaN, not errors."""
    y = np.array([case.state, case.state])
    y[1] = NAN
    e = case.make().energy(y)
    assert np.isfinite(e[0]) and np.isnan(e[1])


# --------------------------------------------------------------------------------------
# Analytic tools
# --------------------------------------------------------------------------------------

BAD_GM = [(0.0, ValueError), (-1.0, ValueError), (NAN, ValueError), (INF, ValueError),
          (True, TypeError), ("1", TypeError), (None, TypeError), (1j, TypeError)]


@pytest.mark.parametrize("gm,exc", BAD_GM, ids=_pid)
def test_elements_bad_gm(gm, exc) -> None:
    with raises(exc, "gm", value=gm):
        kf.elements(gm, KEPLER_STATE)


@pytest.mark.parametrize("gm,exc", BAD_GM, ids=_pid)
def test_propagate_kepler_bad_gm(gm, exc) -> None:
    with raises(exc, "gm", value=gm):
        kf.propagate_kepler(gm, KEPLER_STATE, 1.0)


@pytest.mark.parametrize("gm,exc", BAD_GM, ids=_pid)
def test_kepler_period_bad_gm(gm, exc) -> None:
    with raises(exc, "gm", value=gm):
        kf.kepler_period(gm, 1.0)


def _bad_kepler_states():
    """States the analytic tools refuse (NaN is not among them: a NaN row, a stopped
    orbit's, gives NaN)."""
    out = []
    for bad in (INF, -INF):
        y = KEPLER_STATE.copy()
        y[3] = bad
        out.append((y, ValueError))
    out += [
        (np.ones(5), ValueError), (np.ones(7), ValueError), (np.ones((2, 3)), ValueError),
        (np.float64(1.0), ValueError), (np.zeros((0, 6)), ValueError),
        (KEPLER_STATE.astype(complex), TypeError), (KEPLER_STATE.astype(bool), TypeError),
        ("abcdef", TypeError), (None, TypeError),
    ]
    return out


@pytest.mark.parametrize("y,exc", _bad_kepler_states(), ids=_pid)
def test_elements_bad_state(y, exc) -> None:
    with raises(exc, "y"):
        kf.elements(1.0, y)


@pytest.mark.parametrize("y,exc", _bad_kepler_states(), ids=_pid)
def test_propagate_kepler_bad_state(y, exc) -> None:
    with raises(exc, "y0"):
        kf.propagate_kepler(1.0, y, 1.0)


@pytest.mark.parametrize("y,exc", _bad_kepler_states(), ids=_pid)
def test_areal_velocity_bad_state(y, exc) -> None:
    with raises(exc, "y"):
        kf.areal_velocity(y)


def test_elements_at_r_zero() -> None:
    with raises(ValueError, "y", "r = 0"):
        kf.elements(1.0, [[1, 0, 0, 0, 1, 0], [0, 0, 0, 0, 1, 0]])


def test_propagate_kepler_at_r_zero() -> None:
    with raises(ValueError, "y0"):
        kf.propagate_kepler(1.0, [[1, 0, 0, 0, 1, 0], [0, 0, 0, 0, 1, 0]], 1.0)


@pytest.mark.parametrize(
    "t,exc",
    [(NAN, ValueError), (INF, ValueError), (np.array([0.0, 1.0, -INF]), ValueError),
     (np.ones((2, 2)), ValueError), ("1.0", TypeError), (1j, TypeError), (True, TypeError),
     (np.array([True, False]), TypeError), (None, TypeError)],
    ids=_pid,
)
def test_propagate_kepler_bad_time(t, exc) -> None:
    with raises(exc, "t"):
        kf.propagate_kepler(1.0, KEPLER_STATE, t)


def test_propagate_kepler_absurd_output_rejected() -> None:
    """(10^4 states) x (10^6 times) x 6 values is far above the memory limit: refused
    with ValueError, not an out-of-memory abort of the process."""
    y = np.broadcast_to(KEPLER_STATE, (10**4, 6))
    t = np.broadcast_to(np.float64(1.0), (10**6,))
    with raises(ValueError, "bytes"):
        kf.propagate_kepler(1.0, y, t)


@pytest.mark.parametrize(
    "fn,args,name,exc",
    [
        (kf.kepler_period, (1.0, "2"), "a", TypeError),
        (kf.kepler_period, (1.0, True), "a", TypeError),
        (kf.kepler_period, (1.0, np.array([1j])), "a", TypeError),
        (kf.orbit_radius, ("1", 0.1, 0.0), "ell", TypeError),
        (kf.orbit_radius, (1.0, True, 0.0), "e", TypeError),
        (kf.orbit_radius, (1.0, 0.1, np.array([1j])), "phi", TypeError),
        (kf.orbit_radius, (1.0, 0.1, None), "phi", TypeError),
    ],
    ids=_pid,
)
def test_analytic_wrong_types(fn, args, name, exc) -> None:
    with raises(exc, name):
        fn(*args)


# Pendulum tools.


def _need(name: str):
    return getattr(kf, name)


PERIOD_BAD = [
    ((0.0, 9.81, 0.1), "length", ValueError), ((-1.0, 9.81, 0.1), "length", ValueError),
    ((NAN, 9.81, 0.1), "length", ValueError), ((INF, 9.81, 0.1), "length", ValueError),
    ((1.0, NAN, 0.1), "g", ValueError), ((1.0, INF, 0.1), "g", ValueError),
    ((1.0, 9.81, math.pi), "amplitude", ValueError), ((1.0, 9.81, 4.0), "amplitude", ValueError),
    ((1.0, 9.81, -0.1), "amplitude", ValueError), ((1.0, 9.81, INF), "amplitude", ValueError),
    ((1.0, 9.81, INF), "amplitude", ValueError),
    ((True, 9.81, 0.1), "length", TypeError), ((1.0, "9.81", 0.1), "g", TypeError),
    ((1.0, 9.81, "0.1"), "amplitude", TypeError), ((1.0, 9.81, 1j), "amplitude", TypeError),
]


@pytest.mark.parametrize("args,name,exc", PERIOD_BAD, ids=_pid)
def test_pendulum_period_bad(args, name, exc) -> None:
    fn = _need("pendulum_period")
    with raises(exc, name):
        fn(*args)


def test_pendulum_period_at_pi_says_no_libration() -> None:
    fn = _need("pendulum_period")
    with raises(ValueError, "amplitude"):
        fn(1.0, 9.81, math.pi)
    # A value just below π is a (very long) libration.
    assert np.isfinite(fn(1.0, 9.81, math.nextafter(math.pi, 0.0)))


SMALL_BAD = [
    ((0.0, 9.81), "length", ValueError), ((NAN, 9.81), "length", ValueError),
    ((1.0, NAN), "g", ValueError), ((1.0, INF), "g", ValueError),
    ((True, 9.81), "length", TypeError), ((1.0, "g"), "g", TypeError),
]


@pytest.mark.parametrize("args,name,exc", SMALL_BAD, ids=_pid)
def test_small_angle_period_bad(args, name, exc) -> None:
    fn = _need("small_angle_period")
    with raises(exc, name):
        fn(*args)


CONICAL_BAD = [
    ((0.0, 9.81, 0.5), {}, "length", ValueError), ((-1.0, 9.81, 0.5), {}, "length", ValueError),
    ((NAN, 9.81, 0.5), {}, "length", ValueError), ((1.0, NAN, 0.5), {}, "g", ValueError),
    ((1.0, 9.81, -INF), {}, "theta0", ValueError), ((1.0, 9.81, INF), {}, "theta0", ValueError),
    ((1.0, 9.81, 0.5), {"mass": 0.0}, "mass", ValueError),
    ((1.0, 9.81, 0.5), {"mass": -2.0}, "mass", ValueError),
    ((1.0, 9.81, 0.5), {"mass": NAN}, "mass", ValueError),
    ((1.0, 9.81, True), {}, "theta0", TypeError), ((1.0, 9.81, "0.5"), {}, "theta0", TypeError),
    ((1.0, 9.81, 0.5), {"mass": "1"}, "mass", TypeError),
]


@pytest.mark.parametrize("args,kw,name,exc", CONICAL_BAD, ids=_pid)
def test_conical_pendulum_bad(args, kw, name, exc) -> None:
    fn = _need("conical_pendulum")
    with raises(exc, name):
        fn(*args, **kw)


# --------------------------------------------------------------------------------------
# Orbital elements in, states out
# --------------------------------------------------------------------------------------

SFE_BAD = [
    ((0.0, 1.0, 0.1), {}, "gm", ValueError), ((NAN, 1.0, 0.1), {}, "gm", ValueError),
    ((True, 1.0, 0.1), {}, "gm", TypeError), ((1.0, -INF, 0.1), {}, "a", ValueError),
    ((1.0, INF, 0.1), {}, "a", ValueError), ((1.0, 1.0, INF), {}, "e", ValueError),
    ((1.0, 1.0, -0.1), {}, "e", ValueError), ((1.0, -1.0, 0.5), {}, "a", ValueError),
    ((1.0, 1.0, 1.5), {}, "a", ValueError), ((1.0, 1.0, 0.1), {"inclination": INF}, "inclination", ValueError),
    ((1.0, 1.0, 0.1), {"raan": INF}, "raan", ValueError),
    ((1.0, 1.0, 0.1), {"arg_peri": -INF}, "arg_peri", ValueError),
    ((1.0, -1.0, 2.0), {"true_anomaly": 3.0}, "true_anomaly", ValueError),
    ((1.0, "1", 0.1), {}, "a", TypeError), ((1.0, 1.0, 1j), {}, "e", TypeError),
    ((1.0, 1.0, 0.1), {"true_anomaly": "0"}, "true_anomaly", TypeError),
    ((1.0, np.array([True]), 0.1), {}, "a", TypeError),
]


@pytest.mark.parametrize("args,kw,name,exc", SFE_BAD, ids=_pid)
def test_state_from_elements_bad(args, kw, name, exc) -> None:
    with raises(exc, name):
        kf.state_from_elements(*args, **kw)


# --------------------------------------------------------------------------------------
# Checkpoints: paths and files that are not checkpoints
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("path", [None, 3, 1.5, b"\xff".decode("latin-1").encode(), ["a"]], ids=_pid)
def test_resume_path_of_wrong_type(path) -> None:
    with raises(TypeError, "path"):
        kf.resume(path)


@pytest.mark.parametrize("path", [None, 3, ["a"]], ids=_pid)
def test_simulation_load_path_of_wrong_type(path) -> None:
    with pytest.raises(TypeError, match="path"):
        kf.Simulation.load(path)


def test_resume_missing_file(tmp_path) -> None:
    with pytest.raises(FileNotFoundError):
        kf.resume(tmp_path / "no-such-checkpoint")


@pytest.mark.parametrize(
    "content",
    [b"", b"KEPLER", b"not a checkpoint at all", b"KEPLERFAST-CHECKPOINT\n", b"KEPLERFAST-CHECKPOINT\n" + b"\0" * 44,
     b"KEPLERFAST-CHECKPOINT\n" + b"\1\0\0\0" + b"\xff" * 40, bytes(range(256)) * 4],
    ids=lambda b: f"{len(b)}B",
)
def test_resume_not_a_checkpoint(tmp_path, content) -> None:
    p = tmp_path / "bad.ckpt"
    p.write_bytes(content)
    with pytest.raises(kf.CheckpointError):
        kf.resume(p)
    with pytest.raises(kf.CheckpointError):
        kf.Simulation.load(p)
    assert issubclass(kf.CheckpointError, ValueError)


@pytest.mark.parametrize(
    "kw,name,exc",
    [({"checkpoint_every": 10}, "checkpoint", ValueError),
     ({"checkpoint": "PATH", "checkpoint_every": 0}, "checkpoint_every", ValueError),
     ({"checkpoint": "PATH", "checkpoint_every": 1.5}, "checkpoint_every", TypeError),
     ({"checkpoint": "PATH"}, "checkpoint_every", ValueError),
     ({"checkpoint": 3, "checkpoint_every": 10}, "checkpoint", TypeError)],
    ids=_pid,
)
def test_integrate_bad_checkpoint_arguments(no_work, tmp_path, kw, name, exc) -> None:
    kw = {k: (str(tmp_path / "run.ckpt") if v == "PATH" else v) for k, v in kw.items()}
    with raises(exc, name):
        kf.integrate(kf.Kepler(), KEPLER_STATE, 1e-3, 10**12, **kw)
    assert not (tmp_path / "run.ckpt").exists()
