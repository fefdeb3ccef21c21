"""Runs into a Zarr store (`out=`): the store holds bit for bit what the in-memory run
returns, written one window of rows at a time; checkpoints hold the engine state and the
committed row count only; a run killed with SIGKILL resumes into a store identical to an
uninterrupted run's; bad paths are refused before any work, touching nothing."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import zarr

import keplerfast as kf
from keplerfast import cli, store
from keplerfast.checkpoint import read_file

Y = np.array([kf.state_from_elements(1.0, 1.0, e, 0.3, 0.2, 0.1, 0.5) for e in (0.0, 0.5, 0.9)])
#: A batch with an orbit that falls into the centre and stops.
BATCH = np.concatenate([Y, [[1.0, 0.0, 0.0, 0.0, 0.0, 0.0]]])


def arrays_of(path: Path) -> dict[str, np.ndarray]:
    root = zarr.open_group(store=str(path), mode="r")
    return {name: np.asarray(root[name][...]) for name in root.array_keys()}


def assert_same_run(traj: kf.Trajectory, ref: kf.Trajectory) -> None:
    assert np.array_equal(np.asarray(traj.y[...]), ref.y, equal_nan=True)
    assert np.array_equal(np.asarray(traj.t[...]), ref.t, equal_nan=True)
    assert np.array_equal(traj.final, ref.final)
    assert np.array_equal(traj.status, ref.status) and np.array_equal(traj.stop_step, ref.stop_step)
    for name in ("max_energy_error", "max_angular_momentum_error"):
        assert np.array_equal(getattr(traj, name), getattr(ref, name)), name
    assert (traj.steps, traj.method, traj.dt, traj.system) == (ref.steps, ref.method, ref.dt, ref.system)


@pytest.fixture
def small_windows(monkeypatch: pytest.MonkeyPatch) -> None:
    """Windows of a few rows, so a short run crosses many of them."""
    monkeypatch.setattr(store, "WINDOW_BYTES", 5 * BATCH.size * 8)


@pytest.mark.parametrize("save_every", [None, 1, 7, 1000])
@pytest.mark.parametrize("method", ["yoshida4", "logh"])
@pytest.mark.parametrize("lone", [False, True], ids=["batch", "lone"])
def test_the_store_holds_what_the_in_memory_run_returns(
    tmp_path: Path, small_windows: None, save_every: int | None, method: str, lone: bool
) -> None:
    y0 = BATCH[1] if lone else BATCH
    args = (kf.Kepler(), y0, 0.01, 400, method, save_every)
    ref = kf.integrate(*args, monitor=True)
    traj = kf.integrate(*args, monitor=True, out=tmp_path / "run.zarr")
    assert isinstance(traj.y, zarr.Array) and traj.y.shape == ref.y.shape
    assert_same_run(traj, ref)
    assert_same_run(kf.open(tmp_path / "run.zarr"), ref)
    if save_every == 1:
        assert traj.y.chunks[-2] < traj.y.shape[-2], "the run crossed several windows"
    if not lone and method == "yoshida4":
        # The plunge from rest stops (how it is named is the core's business); the rest run on.
        assert list(traj.status[:3]) == ["ok", "ok", "ok"] and traj.status[3] != "ok"


def test_dask_reads_the_store(tmp_path: Path) -> None:
    import dask.array as da

    kf.integrate(kf.Kepler(), Y, 0.01, 100, save_every=10, out=tmp_path / "run.zarr")
    y = da.from_zarr(str(tmp_path / "run.zarr"), component="y")
    assert y.shape == (3, 11, 6)
    assert np.array_equal(y.compute(), kf.integrate(kf.Kepler(), Y, 0.01, 100, save_every=10).y)


def test_a_checkpoint_holds_the_engine_state_and_the_committed_rows_only(tmp_path: Path, small_windows: None) -> None:
    sizes = []
    for steps in (100, 5_000):
        ckpt = tmp_path / f"{steps}.ckpt"
        kf.integrate(kf.Kepler(), BATCH, 0.001, steps, save_every=1, out=tmp_path / f"{steps}.zarr",
                     checkpoint=ckpt, checkpoint_every=50)
        sizes.append(ckpt.stat().st_size)
        meta, arrays = read_file(ckpt)
        assert set(arrays) == {"states", "snapshot"} and meta["store"]["rows_committed"] > 0
    # Fifty times the rows, the same checkpoint size (but for the digits of its counts),
    # against 5000 rows x 4 orbits x 48 bytes = 960 kB of saved states.
    assert abs(sizes[1] - sizes[0]) < 64 and sizes[1] < 4096


def test_resume_after_sigkill_gives_the_uninterrupted_store(tmp_path: Path) -> None:
    whole, killed, ckpt = tmp_path / "whole.zarr", tmp_path / "killed.zarr", tmp_path / "run.ckpt"
    steps = 3_000_000
    code = (
        "import sys, numpy as np, keplerfast as kf\n"
        "from keplerfast import store\n"
        "store.WINDOW_BYTES = 4 * 8 * 6 * 200\n"   # windows of 200 rows
        f"y = np.array({BATCH.tolist()})\n"
        f"kf.integrate(kf.Kepler(), y, 1e-4, {steps}, 'yoshida6', save_every=500, monitor=True,"
        f" out=sys.argv[1], checkpoint=sys.argv[2], checkpoint_every=100_000)\n"
    )
    subprocess.run([sys.executable, "-c", code, str(whole), str(tmp_path / "whole.ckpt")], check=True, timeout=600)
    child = subprocess.Popen([sys.executable, "-c", code, str(killed), str(ckpt)])
    try:
        deadline = time.monotonic() + 300
        while True:
            assert child.poll() is None, "the run ended before it could be killed"
            assert time.monotonic() < deadline
            committed = zarr.open_group(store=str(killed), mode="r").attrs.get("rows_committed", 0) if (killed / "zarr.json").exists() else 0
            if committed >= 1200:
                break
            time.sleep(0.05)
        os.kill(child.pid, signal.SIGKILL)
        child.wait(timeout=60)
    finally:
        if child.poll() is None:
            child.kill()
    with pytest.raises(store.StoreError, match="has not finished"):
        kf.open(killed)
    resumed = kf.resume(ckpt)
    assert resumed.steps == steps
    a, b = arrays_of(whole), arrays_of(killed)
    assert a.keys() == b.keys()
    for name in a:
        assert np.array_equal(a[name], b[name], equal_nan=True), name
    whole_attrs = dict(zarr.open_group(store=str(whole), mode="r").attrs)
    killed_attrs = dict(zarr.open_group(store=str(killed), mode="r").attrs)
    for key in ("rows_committed", "steps_done", "complete", "steps", "method", "dt", "system"):
        assert whole_attrs[key] == killed_attrs[key], key


def test_bad_store_paths_are_refused_before_any_work(tmp_path: Path) -> None:
    run = (kf.Kepler(), Y, 0.01, 100)
    foreign = tmp_path / "data.zarr"
    foreign.mkdir()
    (foreign / "precious.txt").write_text("keep me")
    with pytest.raises(store.StoreError, match="exists and is not a keplerfast store"):
        kf.integrate(*run, out=foreign)
    assert (foreign / "precious.txt").read_text() == "keep me" and len(list(foreign.iterdir())) == 1
    a_file = tmp_path / "file.zarr"
    a_file.write_text("not a store")
    with pytest.raises(store.StoreError, match="not a keplerfast store"):
        kf.integrate(*run, out=a_file)
    assert a_file.read_text() == "not a store"
    other_zarr = tmp_path / "other.zarr"
    zarr.open_group(store=str(other_zarr), mode="w").attrs["format"] = "someone else's"
    with pytest.raises(store.StoreError, match="not a keplerfast store"):
        kf.integrate(*run, out=other_zarr)
    with pytest.raises(store.StoreError, match="cannot be written"):
        kf.integrate(*run, out="/proc/run.zarr")
    with pytest.raises(store.StoreError, match="does not exist"):
        kf.integrate(*run, out=tmp_path / "no" / "run.zarr")
    with pytest.raises(TypeError, match="out:"):
        kf.integrate(*run, out=3)
    with pytest.raises(ValueError, match="flat batch"):
        kf.integrate(kf.Kepler(), np.stack([Y, Y]), 0.01, 10, out=tmp_path / "2d.zarr")
    # A keplerfast store is replaced by a new run, as a file is.
    kf.integrate(*run, out=tmp_path / "again.zarr")
    kf.integrate(*run[:3], 50, out=tmp_path / "again.zarr")
    assert kf.open(tmp_path / "again.zarr").steps == 50


def test_resume_refuses_a_store_of_another_run(tmp_path: Path) -> None:
    path, ckpt = tmp_path / "run.zarr", tmp_path / "run.ckpt"
    kf.integrate(kf.Kepler(), Y, 0.01, 300, save_every=1, out=path, checkpoint=ckpt, checkpoint_every=100)
    kf.integrate(kf.Kepler(), Y, 0.01, 300, save_every=1, out=path)   # another run takes the path
    before = arrays_of(path)
    with pytest.raises(store.StoreError, match="belongs to another run"):
        kf.resume(ckpt)
    after = arrays_of(path)
    assert all(np.array_equal(before[k], after[k], equal_nan=True) for k in before)


def test_the_cli_writes_a_store_and_plots_it(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.chdir(tmp_path)
    assert cli.main(["run", "kepler", "--elements", "1,0.5,0,0,0,0", "--dt", "0.01", "--steps", "700",
                     "--save-every", "5", "--monitor", "-o", "orbit.zarr"]) == 0
    assert "wrote orbit.zarr" in capsys.readouterr().out
    traj = kf.open("orbit.zarr")
    ref = kf.integrate(kf.Kepler(), kf.state_from_elements(1.0, 1.0, 0.5), 0.01, 700, save_every=5, monitor=True)
    assert_same_run(traj, ref)
    assert cli.main(["plot", "orbit.zarr", "--kind", "energy", "-o", "energy.png"]) == 0
    assert (tmp_path / "energy.png").read_bytes()[:4] == b"\x89PNG"
    (tmp_path / "junk.zarr").mkdir()
    assert cli.main(["run", "kepler", "--state", "1,0,0,0,1,0", "--dt", "0.01", "--steps", "7", "-o", "junk.zarr"]) == 2
    assert "junk.zarr exists and is not a keplerfast store" in capsys.readouterr().err
    assert cli.main(["plot", "junk.zarr", "-o", "x.png"]) == 2
    assert "not a keplerfast store" in capsys.readouterr().err


def test_dask_workers_write_one_store(tmp_path: Path, small_windows: None) -> None:
    import dask
    import dask.array as da

    from keplerfast import dask as kfdask

    states = np.concatenate([BATCH] * 5)            # 20 orbits, one stopping in each quarter
    ref = kf.integrate(kf.Kepler(), states, 0.01, 300, "yoshida4", save_every=3, monitor=True)
    job = kfdask.integrate(kf.Kepler(), da.from_array(states, chunks=(6, 6)), 0.01, 300, "yoshida4",
                           save_every=3, monitor=True, out=tmp_path / "many.zarr")
    # Chunks of 6, 6, 6, 2 orbits: each task writes whole store chunks of its own.
    with dask.config.set(scheduler="threads", num_workers=4):
        traj = job.compute()
    y = zarr.open_group(store=str(tmp_path / "many.zarr"), mode="r")["y"]
    assert 6 % y.chunks[0] == 0
    assert_same_run(traj, ref)
    back = da.from_zarr(str(tmp_path / "many.zarr"), component="y")
    assert np.array_equal(back.compute(), ref.y, equal_nan=True)


def test_open_refuses_what_is_not_a_finished_store(tmp_path: Path) -> None:
    with pytest.raises(TypeError, match="path:"):
        kf.open(3)  # type: ignore[arg-type]
    with pytest.raises(store.StoreError, match="no such store"):
        kf.open(tmp_path / "missing.zarr")
    np.savez(tmp_path / "run.npz", y=np.zeros(3))
    (tmp_path / "empty.zarr").mkdir()
    for path in (tmp_path / "run.npz", tmp_path / "empty.zarr"):
        with pytest.raises(store.StoreError, match="not a keplerfast store"):
            kf.open(path)
    future = tmp_path / "future.zarr"
    kf.integrate(kf.Kepler(), Y, 0.01, 10, out=future)
    zarr.open_group(store=str(future), mode="r+").attrs["format_version"] = 99
    with pytest.raises(store.StoreError, match="version 99"):
        kf.open(future)


def test_two_runs_never_write_one_store(tmp_path: Path) -> None:
    path = tmp_path / "run.zarr"
    code = (
        "import sys, numpy as np, keplerfast as kf\n"
        f"kf.integrate(kf.Kepler(), np.array({Y.tolist()}), 1e-4, 50_000_000, save_every=1_000_000, out=sys.argv[1])\n"
    )
    first = subprocess.Popen([sys.executable, "-c", code, str(path)])
    try:
        deadline = time.monotonic() + 120
        while not (path / "zarr.json").exists():
            assert first.poll() is None and time.monotonic() < deadline
            time.sleep(0.02)
        with pytest.raises(store.StoreError, match="being written by another run"):
            kf.integrate(kf.Kepler(), Y, 0.01, 10, out=path)
        assert (path / "zarr.json").exists()   # the first run's store is untouched
    finally:
        first.kill()
        first.wait(timeout=60)


EVENTS = [kf.Event("pericentre"), kf.Event("apocentre"), kf.Event.crossing(0, 0.0, -1, terminal=True)]


def assert_same_events(traj: kf.Trajectory, ref: kf.Trajectory) -> None:
    assert traj.events.kinds == ref.events.kinds and traj.events.batch_shape == ref.events.batch_shape
    for name in ("orbit", "event", "t", "y"):
        assert np.array_equal(getattr(traj.events, name), getattr(ref.events, name)), name


@pytest.mark.parametrize("schedule", [dict(save_every=7), dict(save_every=None), dict(t_eval=np.linspace(0.0, 20.0, 61)),
                                      # times bunched in one step, across window boundaries
                                      dict(t_eval=np.sort(np.r_[np.linspace(0.0, 20.0, 23), [3.0, 3.0, 3.001, 3.002, 3.0099]]))],
                         ids=["save_every", "ends", "t_eval", "t_eval_bunched"])
@pytest.mark.parametrize("lone", [False, True], ids=["batch", "lone"])
def test_the_store_holds_the_events_and_the_chosen_times_of_the_in_memory_run(
    tmp_path: Path, small_windows: None, schedule: dict, lone: bool
) -> None:
    # Orbits stopping at a terminal event at different times (and one at the centre).
    y0 = BATCH[1] if lone else BATCH
    args = (kf.Kepler(), y0, 0.01, 2_000, "yoshida4")
    ref = kf.integrate(*args, events=EVENTS, **schedule)
    traj = kf.integrate(*args, events=EVENTS, out=tmp_path / "run.zarr", **schedule)
    assert len(ref.events) > 0
    for got in (traj, kf.open(tmp_path / "run.zarr")):
        assert_same_run(got, ref)
        assert_same_events(got, ref)
    if "t_eval" in schedule:
        assert np.array_equal(np.asarray(traj.t[...]), schedule["t_eval"])
        assert traj.y.chunks[-2] < traj.y.shape[-2], "the run crossed several windows"
    root = zarr.open_group(store=str(tmp_path / "run.zarr"), mode="r")
    assert root.attrs["events_committed"] == len(ref.events) == root["events/t"].shape[0]


def test_the_store_takes_events_and_times_backwards_in_time(tmp_path: Path, small_windows: None) -> None:
    times = -np.linspace(0.0, 20.0, 41)
    args = (kf.Kepler(), Y, -0.01, 2_000, "yoshida4")
    ref = kf.integrate(*args, events=EVENTS[:2], t_eval=times)
    traj = kf.integrate(*args, events=EVENTS[:2], t_eval=times, out=tmp_path / "run.zarr")
    assert len(ref.events) > 3 * 4
    assert_same_run(traj, ref)
    assert_same_events(traj, ref)


@pytest.mark.parametrize("schedule", [dict(save_every=50), dict(t_eval=np.linspace(0.0, 30.0, 37))], ids=["save_every", "t_eval"])
def test_a_store_resumed_from_any_checkpoint_has_the_events_of_an_uninterrupted_run(
    tmp_path: Path, small_windows: None, monkeypatch: pytest.MonkeyPatch, schedule: dict
) -> None:
    from keplerfast import checkpoint

    ckpt, out = tmp_path / "run.ckpt", tmp_path / "run.zarr"
    copies: list[bytes] = []
    write = checkpoint.write_file

    def keep_copy(*args: object, **kwargs: object) -> None:
        write(*args, **kwargs)  # type: ignore[arg-type]
        copies.append(ckpt.read_bytes())

    monkeypatch.setattr(checkpoint, "write_file", keep_copy)
    args = (kf.Kepler(), BATCH, 0.01, 3_000, "yoshida6")
    kf.integrate(*args, events=EVENTS[:2], out=out, checkpoint=ckpt, checkpoint_every=700, **schedule)
    monkeypatch.undo()
    ref = kf.integrate(*args, events=EVENTS[:2], **schedule)
    assert len(copies) >= 1 + 3_000 // 700
    counts = set()
    for data in copies:
        ckpt.write_bytes(data)
        counts.add(read_file(ckpt)[0]["store"]["events_committed"])
        # The store holds every event already: resuming cuts it back to the checkpoint's.
        resumed = kf.resume(ckpt)
        assert_same_run(resumed, ref)
        assert_same_events(resumed, ref)
    assert len(counts) > 2, "checkpoints at several event counts"


def test_dask_workers_write_chosen_times_into_one_store(tmp_path: Path, small_windows: None) -> None:
    import dask
    import dask.array as da

    from keplerfast import dask as kfdask

    states = np.concatenate([BATCH] * 5)
    times = np.linspace(0.0, 3.0, 41)
    ref = kf.integrate(kf.Kepler(), states, 0.01, 300, "yoshida4", t_eval=times)
    job = kfdask.integrate(kf.Kepler(), da.from_array(states, chunks=(6, 6)), 0.01, 300, "yoshida4",
                           t_eval=times, out=tmp_path / "many.zarr")
    with dask.config.set(scheduler="threads", num_workers=4):
        traj = job.compute()
    assert_same_run(traj, ref)


@pytest.mark.parametrize("schedule", [dict(save_every=7), dict(t_eval=np.linspace(0.0, 20.0, 61))], ids=["save_every", "t_eval"])
def test_dask_workers_gather_their_events_into_one_store_with_global_orbit_indices(
    tmp_path: Path, small_windows: None, schedule: dict
) -> None:
    import dask
    import dask.array as da

    from keplerfast import dask as kfdask

    # 20 orbits in chunks of 6, 6, 6, 2: terminal events at different times in every
    # chunk, and an orbit falling into the centre in each.
    states = np.concatenate([BATCH] * 5)
    args = (kf.Kepler(), states, 0.01, 2_000, "yoshida4")
    ref = kf.integrate(*args, events=EVENTS, **schedule)
    job = kfdask.integrate(kf.Kepler(), da.from_array(states, chunks=(6, 6)), *args[2:], events=EVENTS,
                           out=tmp_path / "many.zarr", **schedule)
    with dask.config.set(scheduler="threads", num_workers=4):
        traj = job.compute()
    assert set(ref.events.orbit // 6) == {0, 1, 2, 3}, "events in every chunk"
    for got in (traj, kf.open(tmp_path / "many.zarr")):
        assert_same_run(got, ref)
        assert_same_events(got, ref)
    root = zarr.open_group(store=str(tmp_path / "many.zarr"), mode="r")
    assert root.attrs["events_committed"] == len(ref.events) == root["events/t"].shape[0]
    assert "region_events" not in root, "the workers' own event arrays are gathered and removed"
