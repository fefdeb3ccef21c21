"""Hostile use, by class of defect rather than by reproducer: lost checkpointed runs,
memory a call holds beyond what it checked, graphs built before any check, analytic
tools refusing the library's own NaN rows, a `Simulation.step` deaf to Ctrl-C, and wrong
values at the edges of the formulas. Each test tries many inputs of its class (hypothesis
where they vary); the cases first found by hand are among them, named as such."""

from __future__ import annotations

import json
import os
import secrets
import signal
import subprocess
import sys
import textwrap
import time
import tracemalloc
import warnings
from pathlib import Path
from typing import Any, Iterator

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import keplerfast as kf
from keplerfast import _plan, checkpoint

TESTS = str(Path(__file__).resolve().parent)
TIMEOUT = 120  # seconds: a hang guard for child processes, never a speed check


def run_child(code: str, *, timeout: float = TIMEOUT, **kwargs: Any) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True, timeout=timeout, **kwargs
    )


def bits(a: Any) -> np.ndarray:
    arr = np.asarray(a)
    return arr.view(np.uint64) if arr.dtype == np.float64 else arr


# =====================================================================================
# Lost runs: a checkpoint writer owns its temporary files; two writers on a path fail
# =====================================================================================


@pytest.fixture(scope="module")
def live_pid() -> Iterator[int]:
    """A process that stays alive for the module (a writer that is still running)."""
    proc = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(600)"])
    yield proc.pid
    proc.kill()
    proc.wait()


@pytest.fixture(scope="module")
def dead_pid() -> int:
    """The pid of a process that has exited (a writer that crashed)."""
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


NAMES = ["run.ckpt", "run.ckpt.1", "run", "run.ckpt.bak", "x.1-0123456789abcdef.tmp", "a.b"]
OWNERS = ["dead", "live", "ours", "old-format", "user-file"]

# Each example creates files in a fresh directory: hypothesis's function-scoped-fixture
# check does not apply (the tmp_path_factory and pid fixtures are module-wide on purpose).
FILES = settings(max_examples=40, suppress_health_check=[HealthCheck.function_scoped_fixture])


@FILES
@given(target=st.sampled_from(NAMES), others=st.lists(st.tuples(st.sampled_from(NAMES), st.sampled_from(OWNERS)), max_size=10))
def test_taking_a_path_removes_only_its_dead_writers_temporary_files(
    tmp_path_factory: pytest.TempPathFactory, live_pid: int, dead_pid: int, target: str, others: list[tuple[str, str]]
) -> None:
    folder = tmp_path_factory.mktemp("ckpt")
    expected_gone = set()
    for name, owner in others + [(target, "dead")]:
        token = secrets.token_hex(8)
        pid = {"dead": dead_pid, "live": live_pid, "ours": os.getpid()}.get(owner)
        if pid is not None:
            file = f".{name}.{pid}-{token}.tmp"
        elif owner == "old-format":
            file = f".{name}.{token}.tmp"  # no recorded owner: never guessed at
        else:
            file = f".{name}.{token}"  # a user's own file that only looks alike
        (folder / file).write_bytes(b"partial")
        if name == target and owner in ("dead", "ours"):
            expected_gone.add(file)
    before = set(os.listdir(folder))
    with checkpoint.PathLock(folder / target):
        assert (folder / f".{target}.lock").exists()
    assert set(os.listdir(folder)) == before - expected_gone


WRITER = """
import os, sys, time, numpy as np, keplerfast as kf
from keplerfast import checkpoint
sys.path.insert(0, {tests!r})
real_replace = os.replace
paused = []

def replace_after_go(src, dst):
    # Pause the first checkpoint write with its temporary file on disk, so the parent
    # can act while this writer is mid-write.
    if not paused:
        paused.append(1)
        open({ready!r}, "w").close()
        while not os.path.exists({go!r}):
            time.sleep(0.01)
    real_replace(src, dst)

os.replace = replace_after_go
y = kf.state_from_elements(1.0, [1.0, 1.5, 0.7], [0.1, 0.6, 0.9], 0.2, 0.4, 0.6, [0.0, 1.0, 2.0])
tr = kf.integrate(kf.Kepler(), y, 1e-3, 3000, "yoshida6", save_every=100, checkpoint={path!r}, checkpoint_every=700)
np.save({result!r}, tr.y)
"""


def _start_writer(folder: Path, path: Path) -> tuple[subprocess.Popen[str], Path, Path]:
    ready, go, result = folder / "ready", folder / "go", folder / "result.npy"
    code = WRITER.format(tests=TESTS, ready=str(ready), go=str(go), path=str(path), result=str(result))
    child = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + TIMEOUT
    while not ready.exists():
        assert child.poll() is None, child.communicate()
        assert time.monotonic() < deadline, "the writer never reached its first checkpoint"
        time.sleep(0.01)
    return child, go, result


def _writer_result() -> np.ndarray:
    y = kf.state_from_elements(1.0, [1.0, 1.5, 0.7], [0.1, 0.6, 0.9], 0.2, 0.4, 0.6, [0.0, 1.0, 2.0])
    return kf.integrate(kf.Kepler(), y, 1e-3, 3000, "yoshida6", save_every=100).y


def _finish(child: subprocess.Popen[str], go: Path, result: Path) -> None:
    go.touch()
    _, err = child.communicate(timeout=TIMEOUT)
    assert child.returncode == 0, err
    assert np.array_equal(bits(np.load(result)), bits(_writer_result())), "the writer's finished run was lost"


def test_resume_of_one_path_leaves_a_neighbouring_live_writer_alone(tmp_path: Path) -> None:
    """Found by hand: `resume(path)` deleted the live temporary file of a run
    checkpointing to `path + ".1"`, which then died at its next os.replace."""
    path = tmp_path / "run.ckpt"
    y = np.array([1.0, 0.0, 0.0, 0.0, 1.1, 0.0])
    done = kf.integrate(kf.Kepler(), y, 1e-3, 100, checkpoint=path, checkpoint_every=10)
    child, go, result = _start_writer(tmp_path, tmp_path / "run.ckpt.1")
    try:
        live = [p for p in os.listdir(tmp_path) if p.startswith(".run.ckpt.1.") and p.endswith(".tmp")]
        assert len(live) == 1
        for _ in range(3):
            again = kf.resume(path)
            assert np.array_equal(bits(again.y), bits(done.y))
        assert live[0] in os.listdir(tmp_path)
    finally:
        _finish(child, go, result)


def test_a_second_writer_on_one_path_fails_at_once_and_the_first_finishes(tmp_path: Path) -> None:
    path = tmp_path / "run.ckpt"
    child, go, result = _start_writer(tmp_path, path)
    try:
        y = np.array([1.0, 0.0, 0.0, 0.0, 1.1, 0.0])
        with pytest.raises(kf.CheckpointBusyError, match="run.ckpt"):
            kf.integrate(kf.Kepler(), y, 1e-3, 10**9, checkpoint=path, checkpoint_every=5)
        with pytest.raises(kf.CheckpointBusyError):
            kf.resume(path)
        with pytest.raises(kf.CheckpointBusyError):
            kf.Simulation(kf.Kepler(), y, 1e-3).save(path)
        # The same in this process: a run holds its path against its own process too.
        other = tmp_path / "mine.ckpt"
        with checkpoint.PathLock(other), pytest.raises(kf.CheckpointBusyError):
            kf.integrate(kf.Kepler(), y, 1e-3, 10, checkpoint=other, checkpoint_every=5)
    finally:
        _finish(child, go, result)
    # Once the writer is done the path is free again, and its lock file is gone.
    assert kf.resume(path).steps == 3000
    assert sorted(p for p in os.listdir(tmp_path) if p.startswith(".run.ckpt")) == []


# =====================================================================================
# Memory: the check counts everything the call will hold, and refuses before allocating
# =====================================================================================

MEASURE = """
import json, sys, numpy as np, keplerfast as kf
from keplerfast import _plan

def status(field):
    with open("/proc/self/status") as f:
        return next(int(line.split()[1]) * 1024 for line in f if line.startswith(field + ":"))

def rss():
    # The resident memory now, with the peak reset: the call adds its peak minus this.
    with open("/proc/self/clear_refs", "w") as f:
        f.write("5")
    return status("VmRSS")

case = json.loads(sys.argv[1])
system = getattr(kf, case["system"])(**case["params"])
n, dim = case["n"], system.dim
base_state = np.linspace(0.3, 0.9, dim)
base_state[0] = 1.0
y = np.ascontiguousarray(np.tile(base_state, (n, 1)) * (1 + 1e-6 * np.arange(n)[:, None]))
if case["layout"] == "float32":
    y = y.astype(np.float32)
elif case["layout"] == "fortran":
    y = np.asfortranarray(y)
setup = _plan.setup(system, case["method"], 1e-3, True, case["monitor"])
if case["call"] == "integrate":
    plan = _plan.RunPlan.make(case["steps"], case["save_every"], checkpoint=case.get("checkpoint"),
                              checkpoint_every=case.get("checkpoint_every"))
    counted = plan.footprint(setup, y).total
    before = rss()
    kf.integrate(system, y, 1e-3, case["steps"], case["method"], case["save_every"], monitor=case["monitor"],
                 checkpoint=case.get("checkpoint"), checkpoint_every=case.get("checkpoint_every"))
elif case["call"] == "simulation":
    counted = _plan.Footprint(_plan.engine_footprint(setup, y)).total
    before = rss()
    kf.Simulation(system, y, 1e-3, case["method"], monitor=case["monitor"]).step(case["steps"])
else:
    times = np.linspace(0.0, 1.0, case["times"])
    counted = _plan.propagation_footprint(n, case["times"]).total
    before = rss()
    kf.propagate_kepler(1.0, y, times)
print(json.dumps({"counted": counted, "held": status("VmHWM") - before}))
"""

N = 200_000
MEMORY_CASES = [
    dict(call="integrate", system="Kepler", params={}, method="leapfrog", save_every=None, steps=3, layout="c", monitor=False),
    dict(call="integrate", system="Kepler", params={}, method="logh", save_every=1, steps=4, layout="float32", monitor=True),
    dict(call="integrate", system="Kepler", params={"c": 10.0}, method="wh", save_every=2, steps=5, layout="fortran", monitor=True),
    dict(call="integrate", system="TwoBody", params={"m1": 1.0, "m2": 0.5}, method="yoshida4", save_every=None, steps=2, layout="c", monitor=True),
    dict(call="integrate", system="SphericalPendulum", params={}, method="rk4", save_every=3, steps=3, layout="float32", monitor=False),
    dict(call="integrate", system="SimplePendulum", params={}, method="leapfrog", save_every=None, steps=6, layout="c", monitor=False,
         checkpoint="CKPT", checkpoint_every=2),
    dict(call="simulation", system="RadialKepler", params={}, method="yoshida8", steps=2, layout="fortran", monitor=True),
    dict(call="propagate", system="Kepler", params={}, method="leapfrog", times=3, layout="float32", monitor=False),
]


@pytest.mark.parametrize("case", MEMORY_CASES, ids=lambda c: f"{c['call']}-{c['system']}-{c['method']}-{c['layout']}")
def test_the_memory_counted_bounds_the_memory_held(case: dict[str, Any], tmp_path: Path) -> None:
    """The count the check compares with the limit is at least the peak the call
    really adds (measured as the process's peak resident memory), and not wildly more."""
    case = {**case, "n": N}
    if case.get("checkpoint"):
        case["checkpoint"] = str(tmp_path / "run.ckpt")
    out = subprocess.run([sys.executable, "-c", MEASURE, json.dumps(case)], capture_output=True, text=True, timeout=TIMEOUT)
    assert out.returncode == 0, out.stderr
    numbers = json.loads(out.stdout)
    counted, held = numbers["counted"], numbers["held"]
    assert held <= counted + (4 << 20), numbers  # a few MB of allocator and thread slack
    assert counted <= 4 * held + (4 << 20), numbers


@pytest.mark.parametrize("limit_mb", [3500, 1500])
def test_a_huge_batch_under_an_address_space_limit_is_refused_not_aborted(limit_mb: int) -> None:
    """Found by hand: under `ulimit -v 3500000`, integrating 10^7 states for one step
    aborted the interpreter (SIGABRT) in the core's allocation; lower, in engine
    construction. The check knows the address-space limit and refuses at once."""
    out = run_child(f"""
        import resource
        resource.setrlimit(resource.RLIMIT_AS, ({limit_mb} << 20, resource.RLIM_INFINITY))
        import numpy as np, keplerfast as kf
        y = np.zeros((10**7, 6))
        y[:, 0] = 1.0
        y[:, 4] = 1.0
        try:
            kf.integrate(kf.Kepler(), y, 1e-3, 1)
        except (ValueError, MemoryError) as exc:
            print(type(exc).__name__, exc)
        else:
            print("ran")
    """)
    assert out.returncode == 0, (out.returncode, out.stderr[-2000:])
    # Refused by the count, before the engine allocates anything.
    assert out.stdout.startswith("ValueError") and "ulimit" in out.stdout, out.stdout


def _refused_without_allocating(call: Any) -> bool:
    """Whether `call` raises ValueError; when it does, it must have allocated (in Python's
    view) less than 1 MB first."""
    tracemalloc.start()
    try:
        try:
            call()
        except ValueError:
            peak = tracemalloc.get_traced_memory()[1]
            assert peak < 1 << 20, peak
            return True
        return False
    finally:
        tracemalloc.stop()


@settings(max_examples=30, deadline=None)
@given(n=st.integers(1, 10**9), rows=st.integers(1, 10**9), limit=st.integers(0, 10**12))
def test_every_entry_point_refuses_an_oversized_call_before_allocating(n: int, rows: int, limit: int) -> None:
    """Sizes far beyond memory, as broadcast views (no memory of their own): integrate,
    Simulation and propagate_kepler refuse them before allocating, and integrate's
    verdict is its counted footprint against the limit."""
    state = np.array([1.0, 0.0, 0.0, 0.0, 1.1, 0.0])
    y = np.broadcast_to(state, (n, 6))
    setup = _plan.setup(kf.Kepler(), "leapfrog", 1e-3, True, False)
    plan = _plan.RunPlan.make(rows - 1, 1, max_output_bytes=limit)
    need = plan.footprint(setup, y).total
    if need > limit:
        assert _refused_without_allocating(
            lambda: kf.integrate(kf.Kepler(), y, 1e-3, rows - 1, "leapfrog", save_every=1, max_output_bytes=limit)
        )
    if n * 6 * 8 * 4 > _plan.default_memory_limit():
        assert _refused_without_allocating(lambda: kf.Simulation(kf.Kepler(), y, 1e-3))
    if n * rows * 6 * 8 > _plan.default_memory_limit():
        times = np.broadcast_to(0.5, (rows,))
        assert _refused_without_allocating(lambda: kf.propagate_kepler(1.0, y, times))


# =====================================================================================
# keplerfast.dask: every check before the graph, and no O(steps) array
# =====================================================================================


def test_dask_refuses_at_once_what_integrate_refuses() -> None:
    """Found by hand: 4 orbits, steps=3e8, save_every=1 reached 4.8 GB building the
    graph's time array before any check."""
    da = pytest.importorskip("dask.array")
    import keplerfast.dask as kd

    y = da.ones((4, 6), chunks=(2, 6))
    assert _refused_without_allocating(lambda: kd.integrate(kf.Kepler(), y, 1e-3, 3 * 10**8, save_every=1))
    # Without saves, any number of steps builds a graph of O(1) memory.
    tracemalloc.start()
    try:
        traj = kd.integrate(kf.Kepler(), y, 1e-3, 10**15)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 1 << 20 and traj.t.shape == (2,)


@settings(max_examples=40, deadline=None)
@given(
    chunks=st.lists(st.integers(1, 40), min_size=1, max_size=4),
    steps=st.integers(0, 400),
    save_every=st.one_of(st.none(), st.integers(1, 50)),
    limit=st.one_of(st.none(), st.integers(0, 300_000)),
    method=st.sampled_from(["leapfrog", "logh"]),
)
def test_dask_checks_each_chunk_as_the_local_integrate_does(
    chunks: list[int], steps: int, save_every: int | None, limit: int | None, method: str
) -> None:
    """kd.integrate refuses exactly when the local integrate of its largest chunk would
    (the same plan decides both), and it decides before building the graph."""
    da = pytest.importorskip("dask.array")
    import keplerfast.dask as kd

    y = np.tile([1.0, 0.0, 0.0, 0.0, 1.1, 0.0], (sum(chunks), 1))
    largest = y[: max(chunks)]
    try:
        kf.integrate(kf.Kepler(), largest, 1e-3, steps, method, save_every, max_output_bytes=limit)
        local_refused = False
    except ValueError:
        local_refused = True
    dy = da.from_array(y, chunks=(tuple(chunks), 6))
    assert local_refused == _refused_without_allocating(
        lambda: kd.integrate(kf.Kepler(), dy, 1e-3, steps, method, save_every, max_output_bytes=limit)
    )


# =====================================================================================
# NaN in, NaN out: the analytic tools take a stopped orbit's rows
# =====================================================================================


def _orbits(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return kf.state_from_elements(
        1.3, rng.uniform(0.5, 2.0, n), rng.uniform(0.0, 0.95, n), rng.uniform(0, np.pi, n),
        rng.uniform(0, 2 * np.pi, n), rng.uniform(0, 2 * np.pi, n), rng.uniform(0, 2 * np.pi, n),
    )


def _row_results(name: str, y: np.ndarray) -> list[np.ndarray]:
    """Each vectorised analytic function of a batch of Kepler states `(n, 6)`, as arrays
    with the batch on the first axis."""
    if name == "elements":
        e = kf.elements(1.3, y)
        return [np.asarray(getattr(e, f)) for f in e.__dataclass_fields__]
    if name == "areal_velocity":
        return [kf.areal_velocity(y)]
    if name == "propagate_kepler":
        return [kf.propagate_kepler(1.3, y, np.array([0.0, 0.7, -2.0])), kf.propagate_kepler(1.3, y, 0.4)]
    el = kf.elements(1.3, y)
    if name == "state_from_elements":
        return [kf.state_from_elements(1.3, el.a, el.e, el.inclination, el.raan, el.arg_peri, el.true_anomaly)]
    if name == "kepler_period":
        return [kf.kepler_period(1.3, el.a)]
    if name == "orbit_radius":
        return [kf.orbit_radius(el.ell, el.e, el.true_anomaly)]
    theta = np.abs(y).sum(axis=1) % 1.5 + 0.01  # angles in (0, π/2) from each row, NaN where it has one
    if name == "pendulum_period":
        return [kf.pendulum_period(2.0, 9.81, theta)]
    if name == "conical_pendulum":
        return list(kf.conical_pendulum(2.0, 9.81, theta, 1.5))
    raise AssertionError(name)


NAN_FUNCTIONS = ["elements", "areal_velocity", "propagate_kepler", "state_from_elements", "kepler_period",
                 "orbit_radius", "pendulum_period", "conical_pendulum"]


@pytest.mark.parametrize("name", NAN_FUNCTIONS)
@settings(max_examples=25, deadline=None)
@given(data=st.data())
def test_nan_rows_give_nan_rows_and_leave_the_others_alone(name: str, data: st.DataObject) -> None:
    n = data.draw(st.integers(1, 12))
    y = _orbits(n, data.draw(st.integers(0, 2**32 - 1)))
    stopped = np.array(data.draw(st.lists(st.booleans(), min_size=n, max_size=n)))
    column = data.draw(st.sampled_from([None, 0, 3, 5]))  # the whole row, or one value
    hostile = y.copy()
    if column is None:
        hostile[stopped] = np.nan
    else:
        hostile[stopped, column] = np.nan
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # NaN rows must not cost a RuntimeWarning either
        got = _row_results(name, hostile)
        alone = _row_results(name, y[~stopped]) if (~stopped).any() else None
    for i, g in enumerate(got):
        assert np.isnan(g[stopped]).all(), (name, i)
        if alone is not None:
            assert np.array_equal(bits(g[~stopped]), bits(alone[i])), (name, i)


def test_the_tools_take_a_run_with_a_stopped_orbit() -> None:
    """Found by hand: elements and areal_velocity of `traj.y` refused a batch with one
    stopped orbit (its later rows NaN) while `system.energy` passed NaN through."""
    y = np.array([[1.0, 0.0, 0.0, 0.0, 1.0, 0.0], [0.5, 0.0, 0.0, 0.0, 0.0, 0.0]])
    traj = kf.integrate(kf.Kepler(collision_radius=0.05), y, 1e-3, 2000, save_every=100)
    assert traj.status.tolist() == ["ok", "collision"]
    el = kf.elements(1.0, traj.y)
    assert np.isnan(el.a[1, -1]) and np.isfinite(el.a[0]).all()
    assert np.isnan(kf.areal_velocity(traj.y)[1, -1]) and np.isfinite(kf.areal_velocity(traj.y)[0]).all()


@pytest.mark.parametrize(
    "call",
    [
        lambda v: kf.elements(v, [1.0, 0, 0, 0, 1, 0]),
        lambda v: kf.propagate_kepler(v, [1.0, 0, 0, 0, 1, 0], 1.0),
        lambda v: kf.kepler_period(v, 1.0),
        lambda v: kf.state_from_elements(v, 1.0, 0.1),
        lambda v: kf.pendulum_period(v, 9.81, 0.3),
        lambda v: kf.pendulum_period(1.0, v, 0.3),
        lambda v: kf.small_angle_period(v, 9.81),
        lambda v: kf.conical_pendulum(1.0, 9.81, 0.3, v),
    ],
)
@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf])
def test_parameters_must_still_be_finite(call: Any, value: float) -> None:
    with pytest.raises(ValueError):
        call(value)


@pytest.mark.parametrize(
    "call",
    [
        lambda v: kf.elements(1.0, [[1.0, 0, 0, 0, 1, 0], [v, 0, 0, 0, 1, 0]]),
        lambda v: kf.areal_velocity([1.0, 0, 0, 0, v, 0]),
        lambda v: kf.propagate_kepler(1.0, [1.0, 0, 0, v, 1, 0], 1.0),
        lambda v: kf.state_from_elements(1.0, v, 0.1),
        lambda v: kf.pendulum_period(1.0, 9.81, v),
        lambda v: kf.conical_pendulum(1.0, 9.81, v),
    ],
)
@pytest.mark.parametrize("value", [np.inf, -np.inf])
def test_infinite_data_is_still_refused(call: Any, value: float) -> None:
    """NaN marks a stopped orbit; an infinite value marks nothing and is refused."""
    with pytest.raises(ValueError):
        call(value)


# =====================================================================================
# Simulation.step: interruptible chunks, the same bits wherever they fall
# =====================================================================================


# monkeypatch is function-scoped, but every example sets both values it patches afresh.
@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    calls=st.lists(st.integers(0, 700), min_size=1, max_size=6),
    min_work=st.integers(1, 3000),
    seconds=st.sampled_from([1e-9, 1e-4, 0.25]),
    method=st.sampled_from(["yoshida4", "logh", "rk4"]),
)
def test_simulation_step_gives_the_same_bits_wherever_its_chunks_fall(
    monkeypatch: pytest.MonkeyPatch, calls: list[int], min_work: int, seconds: float, method: str
) -> None:
    from keplerfast import simulation

    y = _orbits(5, 7)
    reference = kf.Simulation(kf.Kepler(), y, 1e-3, method, monitor=True)
    # One engine call for all the steps: what the chunks must add up to, bit for bit.
    reference._engine.advance(sum(calls), 0, np.empty((5, 0, reference._engine_dim)), 0, None)
    monkeypatch.setattr(simulation, "_MIN_CHUNK_WORK", min_work)
    monkeypatch.setattr(simulation, "_CALL_SECONDS", seconds)
    sim = kf.Simulation(kf.Kepler(), y, 1e-3, method, monitor=True)
    for n in calls:
        sim.step(n)
    assert sim.steps_done == sum(calls)
    assert np.array_equal(bits(sim._engine.snapshot()), bits(reference._engine.snapshot()))


def test_ctrl_c_stops_a_long_simulation_step_and_it_continues_bit_for_bit() -> None:
    """Found by hand: `Simulation.step(10**10)` ignored Ctrl-C (one long call)."""
    child = subprocess.Popen(
        [sys.executable, "-c", textwrap.dedent("""
            import sys, numpy as np, keplerfast as kf
            y = kf.state_from_elements(1.0, [1.0, 1.5], [0.1, 0.5])
            sim = kf.Simulation(kf.Kepler(), y, 1e-3, "leapfrog")
            print("stepping", flush=True)
            try:
                sim.step(10**10)
            except KeyboardInterrupt:
                done = sim.steps_done
                assert 0 < done < 10**10
                sim.step(1000)
                again = kf.Simulation(kf.Kepler(), y, 1e-3, "leapfrog").step(done + 1000)
                assert np.array_equal(sim.state, again.state)
                print("interrupted after", done, "steps; continued bit for bit")
        """)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    assert child.stdout is not None
    assert child.stdout.readline().strip() == "stepping"
    time.sleep(1.0)  # well into the long call
    child.send_signal(signal.SIGINT)
    out, err = child.communicate(timeout=TIMEOUT)
    assert child.returncode == 0, err
    assert "continued bit for bit" in out, (out, err)


# =====================================================================================
# Edge values: computed in forms that stay exact at the edges
# =====================================================================================


def test_the_edge_values_found_by_hand() -> None:
    assert kf.elements(1.0, [1, 0, 0, 0, 0, 0]).r_apo == 1.0  # bound radial: 2a, a = 0.5
    parabola = kf.elements(1.0, [2, 0, 0, 0, 1, 0])
    assert parabola.energy == 0.0 and np.isnan(parabola.period) and parabola.a == np.inf
    assert kf.pendulum_period(1e-300, 1e300, 1.0) > 0.0
    assert np.isfinite(kf.pendulum_period(1e300, 1e-300, 1.0))


@settings(max_examples=60, deadline=None)
@given(
    r=st.floats(1e-3, 1e3),
    fraction=st.floats(0.0, 0.999),
    gm=st.floats(1e-3, 1e3),
    direction=st.tuples(st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1)).filter(lambda d: np.linalg.norm(d) > 0.1),
    outward=st.booleans(),
)
def test_a_bound_radial_orbit_has_its_apocentre_at_2a(
    r: float, fraction: float, gm: float, direction: tuple[float, float, float], outward: bool
) -> None:
    unit = np.asarray(direction) / np.linalg.norm(direction)
    speed = fraction * np.sqrt(2.0 * gm / r)  # below escape speed: bound
    y = np.concatenate([r * unit, (1.0 if outward else -1.0) * speed * unit])
    el = kf.elements(gm, y)
    assert el.energy < 0.0 and np.isfinite(el.period)
    assert el.r_apo == pytest.approx(2.0 * el.a, rel=1e-9)
    assert el.r_peri == pytest.approx(0.0, abs=1e-9 * r)


@settings(max_examples=60, deadline=None)
@given(log_r=st.integers(-40, 40), log_gm=st.integers(-40, 40), angle=st.floats(0.0, 2 * np.pi),
       direction=st.sampled_from([(1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)]))
def test_an_exact_parabola_has_no_period(log_r: int, log_gm: int, angle: float, direction: tuple[float, ...]) -> None:
    """Energies exactly 0 in floating point (powers of two): a = inf, period NaN (the
    orbit is unbound), r_apo inf; any tangential angle of the velocity."""
    if (log_gm - log_r + 1) % 2:
        log_gm += 1
    r, gm = 2.0**log_r, 2.0**log_gm
    speed = 2.0 ** ((log_gm - log_r + 1) // 2)  # ½v² = gm/r exactly
    pos = r * np.asarray(direction)
    perpendicular = np.roll(np.asarray(direction), 1)
    vel = speed * perpendicular
    el = kf.elements(gm, np.concatenate([pos, vel]))
    assert el.energy == 0.0
    assert el.a == np.inf and np.isnan(el.period) and el.r_apo == np.inf
    assert np.isnan(kf.kepler_period(gm, el.a))


@settings(max_examples=80, deadline=None)
@given(log_l=st.floats(-300, 300), log_g=st.floats(-300, 300), amplitude=st.floats(0.0, 3.0))
def test_pendulum_periods_never_under_or_overflow_in_l_over_g(log_l: float, log_g: float, amplitude: float) -> None:
    """Where the period itself is representable, it comes out right to round-off, however
    far apart l and g are (the ratio l/g alone may under- or overflow)."""
    length, g = 10.0**log_l, 10.0**log_g
    log_root = 0.5 * (np.log(length) - np.log(g))  # √(l/g) by logs
    if not (np.log(1e-290) < log_root < np.log(1e290)):
        return
    exact_root = np.exp(log_root)
    assert kf.small_angle_period(length, g) == pytest.approx(2 * np.pi * exact_root, rel=1e-12)
    ratio = kf.pendulum_period(length, g, amplitude) / kf.small_angle_period(length, g)
    assert ratio == pytest.approx(kf.pendulum_period(1.0, 1.0, amplitude) / kf.small_angle_period(1.0, 1.0), rel=1e-12)
    theta0 = min(max(amplitude / 2, 0.01), 1.5)
    with np.errstate(over="ignore"):  # p_phi ~ l^1.5 √g itself may be past the float range
        cone = kf.conical_pendulum(length, g, theta0)
    assert cone.period == pytest.approx(2 * np.pi * exact_root * np.sqrt(np.cos(theta0)), rel=1e-12)
    assert cone.phi_dot == pytest.approx(1.0 / (exact_root * np.sqrt(np.cos(theta0))), rel=1e-12)


@settings(max_examples=40, deadline=None)
@given(log_a=st.floats(-100, 200), log_gm=st.floats(-100, 100))
def test_kepler_periods_never_overflow_in_a_cubed(log_a: float, log_gm: float) -> None:
    a, gm = 10.0**log_a, 10.0**log_gm
    log_exact = np.log(2 * np.pi) + 1.5 * np.log(a) - 0.5 * np.log(gm)
    if not (np.log(1e-300) < log_exact < np.log(1e300)):
        return
    exact = np.exp(log_exact)
    assert kf.kepler_period(gm, a) == pytest.approx(exact, rel=1e-12)
