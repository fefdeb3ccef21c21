"""Checkpoints lose nothing: a run killed with SIGKILL and resumed, a Simulation saved
and loaded, and an integrate resumed from any of its checkpoints all continue bit for
bit; a damaged or foreign file is refused with CheckpointError, never resumed wrongly."""

from __future__ import annotations

import os
import signal
import struct
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import keplerfast as kf
from keplerfast import checkpoint

FIELDS = ("t", "y", "final", "status", "stop_step", "max_energy_error", "max_angular_momentum_error")


def bits(a: object) -> np.ndarray:
    """The raw bits of a float array (NaN payloads included), other arrays as they are."""
    arr = np.asarray(a)
    return arr.view(np.uint64) if arr.dtype == np.float64 else arr


def assert_same_run(got: kf.Trajectory, want: kf.Trajectory) -> None:
    for name in FIELDS:
        g, w = getattr(got, name), getattr(want, name)
        if w is None:
            assert g is None, name
            continue
        assert np.shape(g) == np.shape(w), name
        assert np.array_equal(bits(g), bits(w)), name
    assert got.steps == want.steps
    assert got.interrupted == want.interrupted


def batch() -> np.ndarray:
    """Four orbits of different size and shape, one of them falling onto the centre
    (it stops with "collision", so NaN rows and a stop record go through the file)."""
    y = kf.state_from_elements(1.0, [1.0, 1.5, 0.7, 2.0], [0.1, 0.6, 0.9, 0.3], 0.2, 0.4, 0.6, [0.0, 1.0, 2.0, 3.0])
    y[3] = [0.5, 0.0, 0.0, 0.0, 0.0, 0.0]
    return y


SYSTEM = kf.Kepler(collision_radius=1e-3)


# --- a real crash ----------------------------------------------------------------------

CHILD = """
import sys, numpy as np, keplerfast as kf
sys.path.insert(0, {tests!r})
from test_checkpoint import SYSTEM, batch
kf.integrate(SYSTEM, batch(), 1e-3, {steps}, "yoshida8", save_every={save_every}, monitor=True,
             checkpoint={path!r}, checkpoint_every={every})
print("finished")
"""


def test_sigkill_mid_run_then_resume_is_bit_identical(tmp_path: Path) -> None:
    steps, save_every, every = 300_000, 700, 3_000  # 700 does not divide 3000: resumes fall between saves
    path = tmp_path / "run.ckpt"
    code = CHILD.format(tests=str(Path(__file__).parent), steps=steps, save_every=save_every, path=str(path), every=every)
    child = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 60
        reached = 0
        while reached < 10 * every:
            assert child.poll() is None, child.communicate()
            assert time.monotonic() < deadline, "the child wrote no checkpoint"
            if path.exists():
                reached = checkpoint.read_file(path)[0]["simulation"]["steps_done"]
            time.sleep(0.005)
        child.send_signal(signal.SIGKILL)
        out, _ = child.communicate(timeout=30)
    finally:
        if child.poll() is None:
            child.kill()
    assert child.returncode == -signal.SIGKILL
    assert b"finished" not in out
    at_crash = checkpoint.read_file(path)[0]["simulation"]["steps_done"]
    assert 0 < at_crash < steps, "the kill did not land mid-run"

    resumed = kf.resume(path)
    # A kill during a write leaves a temporary file; resuming clears it away.
    assert [p.name for p in tmp_path.iterdir()] == ["run.ckpt"]
    uninterrupted = kf.integrate(SYSTEM, batch(), 1e-3, steps, "yoshida8", save_every=save_every, monitor=True)
    assert resumed.status.tolist() == ["ok", "ok", "ok", "collision"]
    assert_same_run(resumed, uninterrupted)


# --- every checkpoint of a run resumes to the same end --------------------------------


@pytest.mark.parametrize(
    "method, save_every, every, steps",
    [("yoshida4", 10, 333, 4_000), ("leapfrog", None, 1_000, 5_000), ("rk4", 7, 21, 300), ("yoshida6", 50, 50, 1_001),
     ("logh", 20, 150, 1_000)],  # time-transformed: the physical time rides in the saved rows
)
def test_resume_from_any_checkpoint(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, method: str, save_every: int | None, every: int, steps: int) -> None:
    path = tmp_path / "run.ckpt"
    copies: list[bytes] = []
    write = checkpoint.write_file

    def keep_copy(*args: object, **kwargs: object) -> None:
        write(*args, **kwargs)  # type: ignore[arg-type]
        copies.append(path.read_bytes())

    monkeypatch.setattr(checkpoint, "write_file", keep_copy)
    kwargs = dict(method=method, save_every=save_every, monitor=True)
    whole = kf.integrate(SYSTEM, batch(), 2e-3, steps, **kwargs, checkpoint=path, checkpoint_every=every)
    monkeypatch.undo()
    # The start, every multiple of `every`, and the end when it is one.
    assert len(copies) == 1 + steps // every
    assert_same_run(whole, kf.integrate(SYSTEM, batch(), 2e-3, steps, **kwargs))
    for i, data in enumerate(copies):
        path.write_bytes(data)
        assert checkpoint.read_file(path)[0]["simulation"]["steps_done"] == min(i * every, steps)
        assert_same_run(kf.resume(path), whole)


def test_lone_state_run_resumes(tmp_path: Path) -> None:
    path = tmp_path / "lone.ckpt"
    y0 = kf.state_from_elements(1.0, 1.0, 0.5)
    whole = kf.integrate(kf.Kepler(), y0, 1e-2, 2_000, save_every=300, checkpoint=path, checkpoint_every=2_000)
    assert whole.status == "ok"
    resumed = kf.resume(path)
    assert resumed.status == "ok" and isinstance(resumed.status, str)
    assert_same_run(resumed, whole)


# --- Simulation.save / load ------------------------------------------------------------


@pytest.mark.parametrize("method", ["leapfrog", "yoshida8", "rk4"])
@pytest.mark.parametrize("compensated", [True, False])
def test_save_load_continues_bit_identically(tmp_path: Path, method: str, compensated: bool) -> None:
    path = tmp_path / "sim.ckpt"
    sim = kf.Simulation(SYSTEM, batch(), 3e-3, method, compensated=compensated, monitor=True)
    sim.step(1_500)
    sim.save(path)
    loaded = kf.Simulation.load(path)
    assert (loaded.method, loaded.dt, loaded.compensated, loaded.monitor) == (method, 3e-3, compensated, True)
    assert loaded.system == sim.system and loaded.steps_done == 1_500
    for s in (sim, loaded):
        s.step(2_345)
    assert np.array_equal(bits(loaded.state), bits(sim.state))
    assert np.array_equal(loaded.status, sim.status)
    assert np.array_equal(loaded.stop_step, sim.stop_step)
    for got, want in zip(loaded.monitored(), sim.monitored()):
        assert np.array_equal(bits(got), bits(want))
    assert loaded.t == sim.t


SYSTEM_STATES = [
    (kf.Kepler(c=8.0), [0.4, 0.0, 0.1, 0.0, 2.0, 0.0]),  # h² is the engine's own per-orbit value
    (kf.SimplePendulum(length=2.0), [[3.0, 0.0], [0.1, 4.0]]),
    (kf.SphericalPendulum(), [[1.0, 0.0, 0.4, 1.7], [3.1, 0.0, 0.0, 0.0]]),  # the second near the top
    (kf.RadialKepler(gm=2.0, c=20.0), [0.5, 0.0, 0.3, 6.0]),
    (kf.TwoBody(m1=1.0, m2=0.3), [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.3, 0.0, 0.0, -0.9, 0.0]),
]


@pytest.mark.parametrize("system, y0", SYSTEM_STATES, ids=lambda v: type(v).__name__ if isinstance(v, kf.System) else "")
def test_save_load_of_every_system(tmp_path: Path, system: kf.System, y0: list) -> None:
    # RK4 drifts in every invariant, so an engine value rebuilt from the current state
    # instead of restored would show.
    sim = kf.Simulation(system, y0, 1e-3, "rk4", monitor=True).step(3_000)
    sim.save(tmp_path / "s.ckpt")
    loaded = kf.Simulation.load(tmp_path / "s.ckpt")
    assert loaded.system == system
    for s in (sim, loaded):
        s.step(3_000)
    assert np.array_equal(bits(loaded.state), bits(sim.state))
    for got, want in zip(loaded.monitored(), sim.monitored()):
        assert np.array_equal(bits(got), bits(want))


def test_save_load_keeps_batch_shape_and_a_lone_state(tmp_path: Path) -> None:
    grid = batch()[:, None, :].repeat(3, axis=1)  # batch shape (4, 3)
    for y0 in (grid, batch()[0]):
        sim = kf.Simulation(kf.Kepler(gm=2.5), y0, 1e-3)
        sim.step(100)
        sim.save(tmp_path / "s.ckpt")
        loaded = kf.Simulation.load(tmp_path / "s.ckpt")
        assert loaded.state.shape == y0.shape
        assert np.array_equal(bits(loaded.step(10).state), bits(sim.step(10).state))


def test_a_run_checkpoint_loads_as_its_simulation(tmp_path: Path) -> None:
    path = tmp_path / "run.ckpt"
    kf.integrate(SYSTEM, batch(), 1e-3, 1_000, checkpoint=path, checkpoint_every=1_000)
    sim = kf.Simulation.load(path)
    direct = kf.Simulation(SYSTEM, batch(), 1e-3).step(1_000)
    assert sim.steps_done == 1_000
    assert np.array_equal(bits(sim.state), bits(direct.state))


def test_resume_refuses_a_simulation_checkpoint(tmp_path: Path) -> None:
    kf.Simulation(SYSTEM, batch(), 1e-3).save(tmp_path / "s.ckpt")
    with pytest.raises(kf.CheckpointError, match="not an integrate run"):
        kf.resume(tmp_path / "s.ckpt")


# --- damaged files ---------------------------------------------------------------------


@pytest.fixture
def saved(tmp_path: Path) -> tuple[Path, bytes]:
    path = tmp_path / "sim.ckpt"
    sim = kf.Simulation(kf.Kepler(), batch()[0], 1e-3, "yoshida4", monitor=True)
    sim.step(10)
    sim.save(path)
    return path, path.read_bytes()


def test_every_single_bit_flip_is_caught(saved: tuple[Path, bytes]) -> None:
    path, good = saved
    flipped = bytearray(good)
    for byte in range(len(good)):
        for bit in range(8):
            flipped[byte] ^= 1 << bit
            path.write_bytes(flipped)
            with pytest.raises(kf.CheckpointError):
                kf.Simulation.load(path)
            flipped[byte] ^= 1 << bit


@pytest.mark.parametrize("keep", [0, 5, 22, 40, 65, 0.5, -1])
def test_truncated_file_is_refused(saved: tuple[Path, bytes], keep: float) -> None:
    path, good = saved
    n = int(len(good) * keep) if isinstance(keep, float) else (len(good) + keep if keep < 0 else keep)
    path.write_bytes(good[:n])
    with pytest.raises(kf.CheckpointError, match="truncated"):
        kf.Simulation.load(path)


def test_trailing_bytes_are_refused(saved: tuple[Path, bytes]) -> None:
    path, good = saved
    path.write_bytes(good + b"\0")
    with pytest.raises(kf.CheckpointError, match="trailing"):
        kf.Simulation.load(path)


def test_other_format_version_is_refused(saved: tuple[Path, bytes]) -> None:
    path, good = saved
    at = len(b"KEPLERFAST-CHECKPOINT\n")
    # The checksum covers the payload only, so this file is intact but of version 2.
    path.write_bytes(good[:at] + struct.pack("<I", checkpoint.FORMAT_VERSION + 1) + good[at + 4 :])
    with pytest.raises(kf.CheckpointError, match="format version 2"):
        kf.Simulation.load(path)


@pytest.mark.parametrize(
    "content", [b"", b"\x89PNG\r\n\x1a\n" + bytes(100), b"PK\x03\x04 an npz or zip", "a text file\n".encode() * 20]
)
def test_foreign_file_is_refused(tmp_path: Path, content: bytes) -> None:
    path = tmp_path / "foreign"
    path.write_bytes(content)
    with pytest.raises(kf.CheckpointError):
        kf.Simulation.load(path)
    with pytest.raises(kf.CheckpointError):
        kf.resume(path)


def test_intact_file_with_a_wrong_engine_state_is_refused(saved: tuple[Path, bytes]) -> None:
    """A well-formed file whose snapshot does not fit its simulation (what a writer bug
    would make): refused, not resumed."""
    path, _ = saved
    meta, arrays = checkpoint.read_file(path)
    arrays["snapshot"] = arrays["snapshot"][:-1]
    checkpoint.write_file(path, meta, arrays)
    with pytest.raises(kf.CheckpointError, match="does not rebuild"):
        kf.Simulation.load(path)


def test_write_is_atomic_and_leaves_no_temporary_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    path = tmp_path / "sim.ckpt"
    sim = kf.Simulation(kf.Kepler(), batch()[0], 1e-3)
    sim.save(path)
    before = path.read_bytes()

    def crash(*args: object) -> None:
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", crash)
    with pytest.raises(OSError, match="disk full"):
        sim.step(5).save(path)
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["sim.ckpt"]


# --- arguments -------------------------------------------------------------------------


@pytest.mark.parametrize(
    "kwargs, error, match",
    [
        ({"checkpoint_every": 10}, ValueError, "checkpoint_every: given without checkpoint"),
        ({"checkpoint": "x.ckpt"}, ValueError, "checkpoint_every: required"),
        ({"checkpoint": "x.ckpt", "checkpoint_every": 0}, ValueError, "checkpoint_every"),
        ({"checkpoint": "x.ckpt", "checkpoint_every": 2.5}, TypeError, "checkpoint_every"),
        ({"checkpoint": "x.ckpt", "checkpoint_every": True}, TypeError, "checkpoint_every"),
        ({"checkpoint": 12, "checkpoint_every": 10}, TypeError, "checkpoint"),
    ],
)
def test_bad_checkpoint_arguments(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, kwargs: dict, error: type, match: str) -> None:
    monkeypatch.chdir(tmp_path)
    with pytest.raises(error, match=match):
        kf.integrate(kf.Kepler(), batch()[0], 1e-3, 100, **kwargs)
    assert list(tmp_path.iterdir()) == []


def test_unwritable_checkpoint_path_raises(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError):
        kf.integrate(kf.Kepler(), batch()[0], 1e-3, 1_000, checkpoint=tmp_path / "no" / "x.ckpt", checkpoint_every=10)


def test_other_keplerfast_version_warns_and_still_resumes(saved: tuple[Path, bytes]) -> None:
    path, _ = saved
    meta, arrays = checkpoint.read_file(path)
    meta["simulation"]["keplerfast"] = "0.0.1"
    checkpoint.write_file(path, meta, arrays)
    with pytest.warns(checkpoint.CheckpointWarning, match="0.0.1"):
        loaded = kf.Simulation.load(path)
    assert loaded.steps_done == 10
