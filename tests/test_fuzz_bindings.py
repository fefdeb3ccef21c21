"""No panic, abort or segfault reaches Python. Hypothesis throws odd
dtypes, shapes, memory layouts and values at every entry point: each call either
returns the right result — real input that is not float64 or not C-contiguous is
converted, as numpy users expect, and must give exactly the float64 C-contiguous
result — or raises TypeError/ValueError."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import keplerfast as kf
from _reliability import systems

CASES = systems(integrable=True)
FUZZ = settings(max_examples=40, deadline=None)
OK_ERRORS = (TypeError, ValueError)

# ------------------------------------------------------------------------------------
# Strategies
# ------------------------------------------------------------------------------------

SPECIAL = [0.0, -0.0, 5e-324, -5e-324, 2.2250738585072014e-308, 1e-300, 1e308, -1e308,
           1.7976931348623157e308, math.inf, -math.inf, math.nan]


def values(allow_special: bool = True) -> st.SearchStrategy[float]:
    regular = st.floats(-3.0, 3.0, allow_nan=False)
    if not allow_special:
        return regular
    return st.one_of(regular, regular, regular, st.sampled_from(SPECIAL))


@st.composite
def base_states(draw, dim: int, special: bool = True) -> np.ndarray:
    """A float64 C-contiguous batch of states: (dim,), (n, dim) or (a, b, dim)."""
    lead = draw(st.sampled_from([(), (1,), (3,), (1, 1), (2, 3), (5,)]))
    shape = lead + (dim,)
    size = int(np.prod(shape))
    flat = draw(st.lists(values(special), min_size=size, max_size=size))
    return np.array(flat, dtype=np.float64).reshape(shape)


def relayout(draw, base: np.ndarray):
    """The same values in another dtype, memory layout or container. Returns the hostile
    object and the float64 C-contiguous array a numpy user expects it to mean (None when
    it must be refused with TypeError)."""
    kind = draw(st.sampled_from([
        "same", "fortran", "reversed", "strided-rows", "strided-last", "readonly", "broadcast",
        "float32", "float16", "int64", "int8", "uint16", "bigendian", "list", "tuple",
        "complex", "bool", "object", "str", "bytes", "datetime", "structured",
    ]))
    b = base
    if kind == "same":
        return b, b
    if kind == "fortran":
        return np.asfortranarray(b), b
    if kind == "reversed":
        # Negative strides: the batch backwards, read as a view.
        rev = b[::-1] if b.ndim > 1 else b
        return rev, np.ascontiguousarray(rev)
    if kind == "strided-rows":
        # Every other row of a bigger buffer (for a lone state: every other value).
        if b.ndim < 2:
            wide = np.zeros(2 * b.size)
            wide[::2] = b
            return wide[::2], b
        big = np.zeros((2 * b.shape[0],) + b.shape[1:])
        big[::2] = b
        return big[::2], b
    if kind == "strided-last":
        wide = np.zeros(b.shape[:-1] + (2 * b.shape[-1],))
        wide[..., ::2] = b
        return wide[..., ::2], b
    if kind == "readonly":
        r = b.copy()
        r.setflags(write=False)
        return r, b
    if kind == "broadcast":
        row = b.reshape(-1, b.shape[-1])[0]
        v = np.broadcast_to(row, (4, b.shape[-1]))
        return v, np.ascontiguousarray(v)
    if kind in ("float32", "float16"):
        with np.errstate(over="ignore"):
            c = b.astype(kind)
        return c, c.astype(np.float64)
    if kind in ("int64", "int8", "uint16"):
        info = np.iinfo(kind)
        clean = np.nan_to_num(b, nan=0.0, posinf=info.max, neginf=info.min)
        # The largest float below info.max + 1, so that the cast never overflows (for
        # int64, float(info.max) itself is 2**63, one past the range).
        top = np.nextafter(np.float64(info.max) + 1.0, 0.0)
        c = np.clip(np.round(clean), info.min, top).astype(kind)
        return c, c.astype(np.float64)
    if kind == "bigendian":
        return b.astype(">f8"), b
    if kind == "list":
        return b.tolist(), b
    if kind == "tuple":
        return _tuples(b.tolist()), b
    if kind == "complex":
        return b.astype(complex), None
    if kind == "bool":
        return (b > 0), None
    if kind == "object":
        return b.astype(object), None
    if kind == "str":
        return b.astype(str), None
    if kind == "bytes":
        return b.astype("S32"), None
    if kind == "datetime":
        return np.zeros(b.shape, dtype="datetime64[s]"), None
    if kind == "structured":
        return np.zeros(b.shape, dtype=[("a", "f8")]), None
    raise AssertionError(kind)


def _tuples(x):
    return tuple(_tuples(v) for v in x) if isinstance(x, list) else x


@st.composite
def hostile_states(draw, dim: int, special: bool = True):
    return relayout(draw, draw(base_states(dim, special)))


ODD_SHAPES = [(), (0,), (0, 0), (7,), (0, 6), (10**9, 0, 6), (2**40, 0, 2), (1, 1, 6), (6, 1), (1, 6, 1)]


def _same(a, b) -> bool:
    if isinstance(a, tuple) or hasattr(a, "_fields"):
        return all(_same(x, y) for x, y in zip(a, b))
    if a is None or b is None:
        return a is b
    a, b = np.asarray(a), np.asarray(b)
    if a.dtype.kind not in "fc" or b.dtype.kind not in "fc":
        return a.dtype == b.dtype and a.shape == b.shape and np.array_equal(a, b)
    return a.dtype == b.dtype and a.shape == b.shape and np.array_equal(a, b, equal_nan=True)


def check_call(fn, hostile, canonical, *, refuse: bool):
    """`fn(hostile)` is `fn(canonical)` exactly, or both raise the same kind of error;
    a refused (non-real) input raises TypeError."""
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore")
        if refuse:
            with pytest.raises(TypeError):
                fn(hostile)
            return
        try:
            expected = fn(canonical)
        except OK_ERRORS as exc:
            with pytest.raises(type(exc)):
                fn(hostile)
            return
        got = fn(hostile)
    assert _same(got, expected)


# ------------------------------------------------------------------------------------
# integrate and Simulation
# ------------------------------------------------------------------------------------


def _trajectory_tuple(tr):
    return (tr.t, tr.y, tr.final, np.asarray(tr.status), np.asarray(tr.stop_step))


@pytest.mark.parametrize("case", CASES, ids=lambda c: c.id)
@FUZZ
@given(data=st.data())
def test_integrate_any_state_layout(case, data) -> None:
    hostile, canonical = data.draw(hostile_states(len(case.state)))
    method = data.draw(st.sampled_from(case.make().methods))
    save_every = data.draw(st.sampled_from([None, 1, 3]))
    sys_ = case.make()
    check_call(lambda y: _trajectory_tuple(kf.integrate(sys_, y, 1e-3, 7, method=method, save_every=save_every)),
               hostile, canonical, refuse=canonical is None)


@pytest.mark.parametrize("case", CASES, ids=lambda c: c.id)
@FUZZ
@given(data=st.data())
def test_simulation_any_state_layout(case, data) -> None:
    hostile, canonical = data.draw(hostile_states(len(case.state)))
    sys_ = case.make()

    def run(y):
        sim = kf.Simulation(sys_, y, 1e-3, method="leapfrog")
        sim.step(5)
        return sim.state, np.asarray(sim.status), sim.t

    check_call(run, hostile, canonical, refuse=canonical is None)


@pytest.mark.parametrize("shape", [s for s in ODD_SHAPES if s != (1, 1, 6)], ids=str)
def test_integrate_odd_shapes(shape) -> None:
    y = np.broadcast_to(np.float64(0.5), shape)
    with pytest.raises(ValueError, match="y0"):
        kf.integrate(kf.Kepler(), y, 1e-3, 3)
    with pytest.raises(ValueError, match="y0"):
        kf.Simulation(kf.Kepler(), y, 1e-3)


def test_integrate_unit_axes() -> None:
    y = np.array([[[1.0, 0, 0, 0, 1.1, 0]]])
    tr = kf.integrate(kf.Kepler(), y, 1e-3, 5, save_every=2)
    solo = kf.integrate(kf.Kepler(), y[0, 0], 1e-3, 5, save_every=2)
    assert tr.y.shape == (1, 1, 4, 6) and tr.final.shape == (1, 1, 6) and tr.status.shape == (1, 1)
    assert np.array_equal(tr.y[0, 0], solo.y)


scalars = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True), st.integers(-10**30, 10**30), st.booleans(),
    st.text(max_size=5), st.none(), st.complex_numbers(max_magnitude=10), st.just(np.float32(0.01)),
    st.just(np.int64(3)), st.just(np.bool_(True)), st.just([1e-3]), st.just(np.array(1e-3)),
)


@FUZZ
@given(dt=scalars, steps=scalars, save_every=st.one_of(st.none(), scalars), threads=st.one_of(st.none(), scalars),
       method=st.one_of(st.sampled_from(["leapfrog", "yoshida4", "rk4"]), st.text(max_size=8), scalars))
def test_integrate_any_arguments(dt, steps, save_every, threads, method) -> None:
    """Random scalars everywhere: a Trajectory or TypeError/ValueError, nothing else.
    (Huge but valid requests are capped so that the test stays short.)"""
    if isinstance(steps, int) and not isinstance(steps, bool) and 0 <= steps:
        steps = min(steps, 20)
    y = np.array([[1.0, 0, 0, 0, 1.1, 0], [1.2, 0, 0.1, 0, 0.9, 0]])
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore")
        try:
            tr = kf.integrate(kf.Kepler(), y, dt, steps, method=method, save_every=save_every, threads=threads,
                              max_output_bytes=10**6)
        except OK_ERRORS:
            return
    assert tr.y.shape[0] == 2 and tr.y.shape[-1] == 6 and tr.final.shape == (2, 6)
    assert isinstance(dt, (int, float, np.floating, np.integer)) and not isinstance(dt, (bool, np.bool_))
    assert math.isfinite(float(dt)) and float(dt) != 0.0


@pytest.mark.parametrize("case", CASES, ids=lambda c: c.id)
@FUZZ
@given(params=st.lists(scalars, min_size=4, max_size=4))
def test_system_parameters_any_value(case, params) -> None:
    names = case.positive + case.finite + case.non_negative + case.optional_positive
    kwargs = dict(zip(names, params))
    try:
        sys_ = case.make(**kwargs)
    except OK_ERRORS:
        return
    for p in case.positive:
        v = getattr(sys_, p)
        assert isinstance(v, float) and math.isfinite(v) and v > 0
    for p in case.finite:
        assert isinstance(getattr(sys_, p), float) and math.isfinite(getattr(sys_, p))
    for p in case.non_negative:
        v = getattr(sys_, p)
        assert isinstance(v, float) and math.isfinite(v) and v >= 0
    for p in case.optional_positive:
        v = getattr(sys_, p)
        assert v is None or (isinstance(v, float) and math.isfinite(v) and v > 0)


# ------------------------------------------------------------------------------------
# Quantity functions
# ------------------------------------------------------------------------------------


def _quantities(case):
    sys_ = case.make()
    out = [("energy", sys_.energy)]
    for name in ("angular_momentum", "p_phi", "momentum", "to_relative"):
        fn = getattr(sys_, name, None)
        if callable(fn):
            out.append((name, fn))
    return out


QUANTITY_CASES = [pytest.param(c, name, id=f"{c.id}-{name}") for c in CASES for name, _ in _quantities(c)]


@pytest.mark.parametrize("case,name", QUANTITY_CASES)
@FUZZ
@given(data=st.data())
def test_quantity_any_layout_and_value(case, name, data) -> None:
    """Quantities accept any real layout, subnormals, ±inf, NaN and 1e308 (NaN rows are
    how stopped orbits look), and give the float64 C-contiguous answer exactly."""
    hostile, canonical = data.draw(hostile_states(len(case.state)))
    fn = getattr(case.make(), name)
    check_call(fn, hostile, canonical, refuse=canonical is None)
    if canonical is not None:
        with np.errstate(all="ignore"):
            out = fn(canonical)
        first = out[0] if isinstance(out, tuple) else out
        assert np.shape(first)[: canonical.ndim - 1] == canonical.shape[:-1]


@pytest.mark.parametrize("case,name", QUANTITY_CASES)
@pytest.mark.parametrize("shape", [(0,), (0, "d"), (10**9, 0, "d"), (1, 1, "d"), ()], ids=str)
def test_quantity_odd_shapes(case, name, shape) -> None:
    d = len(case.state)
    shape = tuple(d if s == "d" else s for s in shape)
    y = np.broadcast_to(np.float64(0.7), shape)
    fn = getattr(case.make(), name)
    if shape in ((), (0,)):
        with pytest.raises(ValueError):
            fn(y)
        return
    with np.errstate(all="ignore"):
        out = fn(y)
    first = out[0] if isinstance(out, tuple) else out
    assert np.shape(first)[: len(shape) - 1] == shape[:-1]


@pytest.mark.parametrize("case", [c for c in CASES if hasattr(c.make(), "effective_potential")], ids=lambda c: c.id)
@FUZZ
@given(data=st.data())
def test_effective_potential_any_input(case, data) -> None:
    q, q_canon = relayout(data.draw, data.draw(st.lists(values(), min_size=1, max_size=5).map(np.array)))
    p, p_canon = relayout(data.draw, data.draw(st.lists(values(), min_size=1, max_size=1).map(np.array)))
    fn = case.make().effective_potential
    with np.errstate(all="ignore"):
        if q_canon is None or p_canon is None:
            with pytest.raises(TypeError):
                fn(q, p)
            return
        try:
            expected = fn(q_canon, p_canon)
        except OK_ERRORS as exc:
            with pytest.raises(type(exc)):
                fn(q, p)
            return
        assert _same(fn(q, p), expected)


# ------------------------------------------------------------------------------------
# Analytic tools
# ------------------------------------------------------------------------------------


@FUZZ
@given(data=st.data())
def test_elements_any_input(data) -> None:
    hostile, canonical = data.draw(hostile_states(6))

    def run(y):
        e = kf.elements(1.0, y)
        return tuple(getattr(e, f) for f in ("ell", "e", "a", "period", "r_peri", "r_apo", "inclination",
                                              "raan", "arg_peri", "true_anomaly", "energy", "h"))

    check_call(run, hostile, canonical, refuse=canonical is None)


@FUZZ
@given(data=st.data())
def test_propagate_kepler_any_input(data) -> None:
    hostile, canonical = data.draw(hostile_states(6))
    t = data.draw(st.one_of(
        st.floats(-100, 100), st.sampled_from(SPECIAL),
        st.lists(st.floats(-100, 100), min_size=0, max_size=4).map(np.array),
        st.just(np.arange(3.0)[::-1]), st.just(np.array([1.0, 2.0], dtype=np.float32)),
        st.just(np.array([1, 2], dtype=np.int8)),
    ))
    check_call(lambda y: kf.propagate_kepler(1.0, y, t), hostile, canonical, refuse=canonical is None)


@FUZZ
@given(t_hostile=st.data())
def test_propagate_kepler_time_layouts(t_hostile) -> None:
    base = t_hostile.draw(st.lists(st.floats(-50, 50), min_size=1, max_size=5).map(np.array))
    hostile, canonical = relayout(t_hostile.draw, base[None, :])
    y0 = np.array([1.0, 0, 0, 0, 1.1, 0.1])
    check_call(lambda t: kf.propagate_kepler(1.0, y0, np.asarray(t).reshape(-1)), hostile, canonical,
               refuse=canonical is None)


@FUZZ
@given(data=st.data())
def test_areal_velocity_any_input(data) -> None:
    hostile, canonical = data.draw(hostile_states(6))
    check_call(kf.areal_velocity, hostile, canonical, refuse=canonical is None)


ANALYTIC_ARGS = {"kepler_period": 2, "orbit_radius": 3, "pendulum_period": 3, "small_angle_period": 2,
                 "conical_pendulum": 4, "state_from_elements": 7}


@pytest.mark.parametrize("fn", sorted(ANALYTIC_ARGS))
@FUZZ
@given(data=st.data())
def test_analytic_functions_any_input(fn, data) -> None:
    """Array arguments in any layout and dtype (scalars as Python floats): the same
    result as float64 C-contiguous arguments, or TypeError/ValueError."""
    f = getattr(kf, fn)
    args, canon = [], []
    for i in range(ANALYTIC_ARGS[fn]):
        if i == 0 and fn in ("kepler_period", "state_from_elements"):  # gm: a scalar
            gm = data.draw(st.one_of(st.just(1.0), scalars))
            args.append(gm)
            canon.append(gm)
            continue
        arr = data.draw(st.lists(values(), min_size=1, max_size=3).map(np.array))
        if data.draw(st.booleans()):
            args.append(float(arr[0]))
            canon.append(float(arr[0]))
        else:
            h, c = relayout(data.draw, arr)
            args.append(h)
            canon.append(c)
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore")
        if any(c is None for c in canon):
            with pytest.raises(OK_ERRORS):
                f(*args)
            return
        try:
            expected = f(*canon)
        except OK_ERRORS as exc:
            with pytest.raises(type(exc)):
                f(*args)
            return
        got = f(*args)
    assert _same(got, expected)


# ------------------------------------------------------------------------------------
# Checkpoint files: corrupted bytes, and well-formed files with hostile contents
# ------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def run_checkpoint(tmp_path_factory):
    path = tmp_path_factory.mktemp("ckpt") / "run.ckpt"
    y = np.array([[1.0, 0, 0, 0, 1.1, 0], [1.2, 0, 0.1, 0, 0.9, 0], [0.9, 0.1, 0, 0, 1.2, 0]])
    full = kf.integrate(kf.Kepler(), y, 1e-3, 50, save_every=10, checkpoint=path, checkpoint_every=20)
    return path.read_bytes(), full


@FUZZ
@given(data=st.data())
def test_corrupted_checkpoint_bytes_are_refused(run_checkpoint, data, tmp_path_factory) -> None:
    """Any flipped byte, truncation or appended garbage: CheckpointError (a ValueError)."""
    raw, _ = run_checkpoint
    edit = data.draw(st.sampled_from(["flip", "truncate", "append"]))
    b = bytearray(raw)
    if edit == "flip":
        i = data.draw(st.integers(0, len(b) - 1))
        b[i] ^= data.draw(st.integers(1, 255))
    elif edit == "truncate":
        b = b[: data.draw(st.integers(0, len(b) - 1))]
    else:
        b += data.draw(st.binary(min_size=1, max_size=16))
    p = tmp_path_factory.mktemp("bad") / "run.ckpt"
    p.write_bytes(bytes(b))
    with pytest.raises(kf.CheckpointError):
        kf.resume(p)
    with pytest.raises(kf.CheckpointError):
        kf.Simulation.load(p)


def _leaves(x, path=()):
    if isinstance(x, dict):
        for k, v in x.items():
            yield from _leaves(v, path + (k,))
    elif isinstance(x, list):
        for i, v in enumerate(x):
            yield from _leaves(v, path + (i,))
    else:
        yield path


def _set(x, path, value):
    for k in path[:-1]:
        x = x[k]
    x[path[-1]] = value


json_values = st.one_of(
    st.none(), st.booleans(), st.integers(-(2**70), 2**70), st.floats(allow_nan=True), st.text(max_size=6),
    st.lists(st.integers(-3, 3), max_size=3), st.dictionaries(st.text(max_size=3), st.integers(), max_size=2),
)


@FUZZ
@given(data=st.data())
def test_well_formed_checkpoint_with_hostile_contents(run_checkpoint, data, tmp_path_factory) -> None:
    """A file with a valid checksum whose description or arrays were tampered with:
    resumed (then a Trajectory of the right shape) or refused with a ValueError or
    TypeError — never a crash. (The run's length stays small to keep this test short.)"""
    from keplerfast import checkpoint as ck

    raw, full = run_checkpoint
    src = tmp_path_factory.mktemp("src") / "run.ckpt"
    src.write_bytes(raw)
    meta, arrays = ck.read_file(src)
    target = data.draw(st.sampled_from(["meta", "array"]))
    if target == "meta":
        paths = [p for p in _leaves(meta) if p not in (("run", "steps"), ("run", "save_every"))]
        path = data.draw(st.sampled_from(paths))
        _set(meta, path, data.draw(json_values))
    else:
        name = data.draw(st.sampled_from(sorted(arrays)))
        a = arrays[name].copy()
        i = data.draw(st.integers(0, a.size - 1))
        a.reshape(-1)[i] = data.draw(st.sampled_from(SPECIAL + [123456.0, -1.0, 2.0**64]))
        if data.draw(st.booleans()):
            a = a.reshape(-1)[: data.draw(st.integers(0, a.size))]
        arrays[name] = a
    bad = tmp_path_factory.mktemp("bad") / "run.ckpt"
    ck.write_file(bad, meta, arrays)
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore")
        try:
            tr = kf.resume(bad)
        except OK_ERRORS:
            return
    assert tr.y.shape[-1] == tr.final.shape[-1]
