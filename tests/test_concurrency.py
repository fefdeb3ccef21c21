"""Concurrency: calls from several Python threads at once are safe
and give the serial results bit for bit; one Simulation stepped from two threads works
or raises a clear error; systems are immutable and picklable; a process forked after a
parallel call does not deadlock. Every wait has a timeout, so a deadlock fails a test
instead of hanging the suite."""

from __future__ import annotations

import copy
import dataclasses
import multiprocessing as mp
import pickle
import threading
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

import keplerfast as kf
from _reliability import batch_of, systems

CASES = systems(integrable=True)
LANES = kf._core.LANES
TIMEOUT = 60.0


def _kepler_batches(k: int, n: int) -> list[np.ndarray]:
    base = batch_of(next(c for c in CASES if c.cls_name == "Kepler"), n)
    return [base * (1.0 + 0.01 * i) for i in range(k)]


def _run(args):
    sys_, y, method, threads = args
    tr = kf.integrate(sys_, y, 1e-3, 300, method=method, save_every=50, threads=threads, monitor=True)
    return tr.y, tr.final, np.asarray(tr.status), tr.max_energy_error


def _equal(a, b) -> bool:
    return all(np.array_equal(x, y, equal_nan=x.dtype.kind == "f") for x, y in zip(a, b))


@pytest.mark.parametrize("threads", [None, 1, 2])
def test_threads_at_once_match_serial(threads) -> None:
    """4 Python threads × 8 batches (some lone states, some several blocks), mixed
    systems and methods, all at once: each result equals its serial run."""
    jobs = []
    for i, y in enumerate(_kepler_batches(4, 2 * LANES + 3)):
        jobs.append((kf.Kepler(), y, ["leapfrog", "yoshida4", "rk4", "yoshida8"][i], threads))
        jobs.append((kf.Kepler(), y[i], "yoshida4", threads))
    for case in CASES:
        if case.cls_name != "Kepler":
            jobs.append((case.make(), batch_of(case, LANES + 1), "yoshida4", threads))
    serial = [_run(j) for j in jobs]
    with ThreadPoolExecutor(max_workers=4) as pool:
        futures = [pool.submit(_run, j) for j in jobs * 2]
        results = [f.result(timeout=TIMEOUT) for f in futures]
    for got, want in zip(results, serial * 2):
        assert _equal(got, want)


def test_threads_calling_every_entry_point() -> None:
    """Quantities, elements and the exact propagator from 4 threads at once."""
    y = _kepler_batches(1, 3 * LANES)[0]
    t = np.linspace(0.0, 5.0, 7)
    calls = [
        lambda: kf.propagate_kepler(1.0, y, t),
        lambda: kf.Kepler().energy(y),
        lambda: kf.Kepler().angular_momentum(y),
        lambda: kf.elements(1.0, y).e,
        lambda: kf.Simulation(kf.Kepler(), y, 1e-3).step(100).state,
    ]
    serial = [c() for c in calls]
    with ThreadPoolExecutor(max_workers=4) as pool:
        futures = [pool.submit(calls[i % len(calls)]) for i in range(40)]
        for i, f in enumerate(futures):
            assert np.array_equal(f.result(timeout=TIMEOUT), serial[i % len(calls)])


def test_the_gil_is_released_during_a_run() -> None:
    """While one thread integrates a long batch, another Python thread keeps running
    (it would be frozen if the engine held the GIL)."""
    y = _kepler_batches(1, 2 * LANES)[0]
    ticks = []
    done = threading.Event()

    def ticker():
        while not done.is_set():
            ticks.append(1)
            done.wait(0.001)

    th = threading.Thread(target=ticker)
    th.start()
    try:
        # One engine call of ~0.3-1 s (a single chunk: below the chunking threshold).
        sim = kf.Simulation(kf.Kepler(), y, 1e-4, method="yoshida8")
        before = len(ticks)
        sim.step(20_000, threads=1)
        during = len(ticks) - before
    finally:
        done.set()
        th.join(TIMEOUT)
    assert during > 5, f"the ticker ran {during} times during the engine call"


def test_one_simulation_from_two_threads() -> None:
    """Either both step calls run (one after the other: the state is that of 2k serial
    steps) or one is refused with a clear RuntimeError; never a crash or a torn state."""
    y = _kepler_batches(1, 2 * LANES)[0]
    k = 3000
    for _ in range(5):
        sim = kf.Simulation(kf.Kepler(), y, 1e-3, method="yoshida4")
        errors: list[BaseException] = []
        barrier = threading.Barrier(2)

        def work():
            barrier.wait(TIMEOUT)
            try:
                sim.step(k)
            except BaseException as exc:  # noqa: BLE001 - the test inspects it
                errors.append(exc)

        threads = [threading.Thread(target=work) for _ in range(2)]
        for th in threads:
            th.start()
        for th in threads:
            th.join(TIMEOUT)
            assert not th.is_alive(), "a step call hung"
        for exc in errors:
            assert isinstance(exc, RuntimeError), repr(exc)
            assert "another thread" in str(exc), str(exc)
        runs = 2 - len(errors)
        assert runs >= 1
        assert sim.steps_done == runs * k
        ref = kf.Simulation(kf.Kepler(), y, 1e-3, method="yoshida4").step(runs * k)
        assert np.array_equal(sim.state, ref.state)


def test_reading_a_simulation_while_another_thread_steps_it() -> None:
    y = _kepler_batches(1, 2 * LANES)[0]
    sim = kf.Simulation(kf.Kepler(), y, 1e-3, method="yoshida8")
    stop = threading.Event()
    seen: list[object] = []

    def reader():
        while not stop.is_set():
            try:
                s = sim.state
                seen.append(s.shape)
            except RuntimeError as exc:
                seen.append(exc)

    th = threading.Thread(target=reader)
    th.start()
    try:
        for _ in range(5):
            sim.step(500)
    finally:
        stop.set()
        th.join(TIMEOUT)
    assert not th.is_alive()
    assert all(s == y.shape or (isinstance(s, RuntimeError) and str(s)) for s in seen)
    ref = kf.Simulation(kf.Kepler(), y, 1e-3, method="yoshida8").step(2500)
    assert np.array_equal(sim.state, ref.state)


# ------------------------------------------------------------------------------------
# Immutable, picklable systems
# ------------------------------------------------------------------------------------


@pytest.mark.parametrize("case", systems(), ids=lambda c: c.id)
def test_systems_are_immutable(case) -> None:
    sys_ = case.make()
    for f in dataclasses.fields(sys_):
        with pytest.raises(dataclasses.FrozenInstanceError):
            setattr(sys_, f.name, 2.0)
        with pytest.raises(dataclasses.FrozenInstanceError):
            delattr(sys_, f.name)
    with pytest.raises(dataclasses.FrozenInstanceError):
        sys_.new_attribute = 1
    assert hash(sys_) == hash(case.make())  # usable as a key


@pytest.mark.parametrize("case", CASES, ids=lambda c: c.id)
@pytest.mark.parametrize("protocol", [0, pickle.HIGHEST_PROTOCOL])
def test_systems_pickle_and_copy(case, protocol) -> None:
    sys_ = case.make()
    for other in (pickle.loads(pickle.dumps(sys_, protocol)), copy.copy(sys_), copy.deepcopy(sys_)):
        assert other == sys_ and type(other) is type(sys_)
        y = batch_of(case, 3)
        a = kf.integrate(sys_, y, 1e-3, 20)
        b = kf.integrate(other, y, 1e-3, 20)
        assert np.array_equal(a.y, b.y)


def test_trajectory_pickles() -> None:
    tr = kf.integrate(kf.Kepler(), _kepler_batches(1, 5)[0], 1e-3, 30, save_every=10, monitor=True)
    back = pickle.loads(pickle.dumps(tr))
    assert np.array_equal(back.y, tr.y) and np.array_equal(back.status, tr.status)
    assert back.system == tr.system
    with pytest.raises(dataclasses.FrozenInstanceError):
        tr.steps = 3


def test_simulation_pickle_works_or_refuses_clearly() -> None:
    sim = kf.Simulation(kf.Kepler(), _kepler_batches(1, 3)[0], 1e-3).step(10)
    try:
        data = pickle.dumps(sim)
    except (TypeError, pickle.PicklingError) as exc:
        assert str(exc)
        return
    back = pickle.loads(data)
    assert np.array_equal(back.state, sim.state) and back.steps_done == sim.steps_done


# ------------------------------------------------------------------------------------
# fork after a parallel call
# ------------------------------------------------------------------------------------


def _child_work(q) -> None:
    try:
        y = _kepler_batches(1, 3 * LANES)[0]
        tr = kf.integrate(kf.Kepler(), y, 1e-3, 200, threads=2)
        tr_default = kf.integrate(kf.Kepler(), y, 1e-3, 200)
        p = kf.propagate_kepler(1.0, y, np.array([0.5, 1.0]))
        q.put(("ok", tr.final, tr_default.final, p))
    except BaseException as exc:  # noqa: BLE001 - reported to the parent
        q.put(("error", repr(exc), None, None))


def _fork_and_check(expect_final, expect_prop) -> None:
    ctx = mp.get_context("fork")
    q = ctx.Queue()
    proc = ctx.Process(target=_child_work, args=(q,))
    proc.start()
    try:
        kind, final, final_default, prop = q.get(timeout=TIMEOUT)
    except Exception:  # queue.Empty: the child is stuck
        proc.kill()
        proc.join(5)
        pytest.fail("the forked child deadlocked (no result within the timeout)")
    proc.join(TIMEOUT)
    if proc.is_alive():
        proc.kill()
        proc.join(5)
        pytest.fail("the forked child did not exit")
    assert kind == "ok", final
    assert proc.exitcode == 0
    assert np.array_equal(final, expect_final) and np.array_equal(final_default, expect_final)
    assert np.array_equal(prop, expect_prop)


def test_fork_after_a_parallel_call() -> None:
    y = _kepler_batches(1, 3 * LANES)[0]
    # Start the pools (every thread count the child will use) and the propagator.
    final = kf.integrate(kf.Kepler(), y, 1e-3, 200, threads=2).final
    assert np.array_equal(kf.integrate(kf.Kepler(), y, 1e-3, 200).final, final)
    prop = kf.propagate_kepler(1.0, y, np.array([0.5, 1.0]))
    for _ in range(2):
        _fork_and_check(final, prop)
    # And the parent's pools still work afterwards.
    assert np.array_equal(kf.integrate(kf.Kepler(), y, 1e-3, 200, threads=2).final, final)


def test_fork_while_another_thread_integrates() -> None:
    """The parent keeps a parallel run going in a thread while it forks: the child must
    not inherit a pool (or a lock) it then waits on forever."""
    y = _kepler_batches(1, 3 * LANES)[0]
    final = kf.integrate(kf.Kepler(), y, 1e-3, 200, threads=2).final
    prop = kf.propagate_kepler(1.0, y, np.array([0.5, 1.0]))
    stop = threading.Event()

    def busy():
        while not stop.is_set():
            kf.integrate(kf.Kepler(), y, 1e-3, 2000, threads=2)

    th = threading.Thread(target=busy)
    th.start()
    try:
        for _ in range(3):
            _fork_and_check(final, prop)
    finally:
        stop.set()
        th.join(TIMEOUT)
