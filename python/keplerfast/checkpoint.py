"""Checkpoints that lose nothing: a `Simulation`, or an `integrate` run part-way, in one
file from which the run continues bit for bit as if it had never stopped.

The file is self-describing and holds no pickled code. All numbers little-endian:

    magic    b"KEPLERFAST-CHECKPOINT\\n"   (22 bytes: anything else is a foreign file)
    version  uint32                        FORMAT_VERSION
    length   uint64                        bytes in the payload (a shorter file is truncated)
    sha256   32 bytes                      digest of the payload (catches corruption)
    payload  uint64 n, then n bytes of UTF-8 JSON describing the run, then the arrays'
             raw bytes back to back; the JSON's "arrays" gives each one's dtype, shape
             and offset. The engine snapshot is stored as raw float64 bits.

Writes are atomic: a temporary file in the same directory, fsync, `os.replace`, fsync
of the directory, so a crash at any moment leaves the old checkpoint or the new one.
"""

from __future__ import annotations

import glob
import hashlib
import json
import os
import secrets
import struct
import warnings
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any, BinaryIO, Iterator

import numpy as np

from . import _catalog
from . import _validation as check

if TYPE_CHECKING:
    from .simulation import Simulation, Trajectory

FORMAT_VERSION = 1
_MAGIC = b"KEPLERFAST-CHECKPOINT\n"
_HEADER = struct.Struct("<IQ32s")
_LENGTH = struct.Struct("<Q")
_DTYPES = {"<f8": np.dtype("<f8"), "<i8": np.dtype("<i8")}


class CheckpointError(ValueError):
    """A checkpoint file that cannot be resumed: truncated, corrupted, of another
    format version, or not a keplerfast checkpoint at all."""


class CheckpointWarning(UserWarning):
    """A checkpoint written by another keplerfast version: it resumes, but bit-identity
    with the uninterrupted run is promised only within one version."""


def _path(name: str, value: Any) -> Path:
    if not isinstance(value, (str, os.PathLike)):
        raise TypeError(f"{name}: expected a file path (str or os.PathLike), got {value!r}")
    return Path(value)


def _version() -> str:
    import keplerfast

    return keplerfast.__version__


# --- the container -------------------------------------------------------------------


def write_file(path: str | os.PathLike[str], meta: dict[str, Any], arrays: dict[str, np.ndarray]) -> None:
    """Writes `meta` (JSON-able) and `arrays` atomically to `path`."""
    target = _path("path", path)
    layout = {}
    blobs: list[bytes | memoryview] = []
    offset = 0
    for name, arr in arrays.items():
        dtype = np.asarray(arr).dtype.newbyteorder("<").str
        if dtype not in _DTYPES:
            raise TypeError(f"checkpoint array {name}: unsupported dtype {np.asarray(arr).dtype}")
        a = np.ascontiguousarray(arr, dtype=dtype)
        layout[name] = {"dtype": dtype, "shape": list(a.shape), "offset": offset}
        # The array's own bytes, not a copy: a run's saved states can be large.
        blobs.append(a.reshape(-1).data.cast("B"))
        offset += a.nbytes
    text = json.dumps({**meta, "arrays": layout}, allow_nan=True).encode()
    parts: list[bytes | memoryview] = [_LENGTH.pack(len(text)), text, *blobs]
    digest = hashlib.sha256()
    for part in parts:
        digest.update(part)
    header = _MAGIC + _HEADER.pack(FORMAT_VERSION, sum(len(p) for p in parts), digest.digest())

    with atomic_file(target) as f:
        f.write(header)
        for part in parts:
            f.write(part)


@contextmanager
def atomic_file(path: Path) -> Iterator[BinaryIO]:
    """A file to write `path` through: a temporary file in the same directory that
    replaces `path` only once complete and on disk (then the directory entry is synced
    too), so a crash at any moment leaves the old file or the new one."""
    tmp = path.parent / f".{path.name}.{secrets.token_hex(8)}.tmp"
    # os.open with 0o666 honours the umask, as a plain open() would.
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
    try:
        with os.fdopen(fd, "wb") as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        # Includes KeyboardInterrupt: the previous file stays, the half-written one goes.
        tmp.unlink(missing_ok=True)
        raise
    dir_fd = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(dir_fd)
    finally:
        os.close(dir_fd)


def read_file(path: str | os.PathLike[str]) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """The `meta` and `arrays` of a checkpoint, after checking magic, version, length
    and checksum; CheckpointError when any of them is wrong."""
    source = _path("path", path)
    data = source.read_bytes()
    head = len(_MAGIC) + _HEADER.size
    if not data.startswith(_MAGIC) and not _MAGIC.startswith(data):
        raise CheckpointError(f"{source}: not a keplerfast checkpoint (no checkpoint signature at the start)")
    if len(data) < head:
        raise CheckpointError(f"{source}: truncated checkpoint ({len(data)} bytes, shorter than its header)")
    version, length, digest = _HEADER.unpack_from(data, len(_MAGIC))
    if version != FORMAT_VERSION:
        raise CheckpointError(
            f"{source}: checkpoint format version {version}; this keplerfast reads version {FORMAT_VERSION}"
        )
    payload = data[head:]
    if len(payload) != length:
        what = "truncated" if len(payload) < length else "has trailing bytes"
        raise CheckpointError(f"{source}: checkpoint {what} (payload of {len(payload)} bytes, expected {length})")
    if hashlib.sha256(payload).digest() != digest:
        raise CheckpointError(f"{source}: checkpoint corrupted (SHA-256 of the payload does not match)")
    try:
        (n,) = _LENGTH.unpack_from(payload, 0)
        meta = json.loads(payload[_LENGTH.size : _LENGTH.size + n].decode())
        blob = memoryview(payload)[_LENGTH.size + n :]
        arrays = {}
        for name, spec in meta.pop("arrays").items():
            dtype = _DTYPES[spec["dtype"]]
            shape = tuple(int(s) for s in spec["shape"])
            if any(s < 0 for s in shape):
                raise ValueError(f"array {name} has a negative extent")
            count = int(np.prod(shape, dtype=np.int64))
            start = int(spec["offset"])
            if start < 0 or start + count * dtype.itemsize > len(blob):
                raise ValueError(f"array {name} runs past the end of the file")
            arrays[name] = np.frombuffer(blob, dtype=dtype, count=count, offset=start).reshape(shape).copy()
    except (KeyError, TypeError, ValueError, struct.error, UnicodeDecodeError) as exc:
        # The checksum matched, so the writer made this: say so rather than guess.
        raise CheckpointError(f"{source}: malformed checkpoint contents ({exc})") from None
    return meta, arrays


# --- simulations ---------------------------------------------------------------------


def _describe(sim: "Simulation") -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    meta = {
        "keplerfast": _version(),
        "system": _catalog.to_record(sim.system),
        "method": sim.method,
        "dt": sim.dt,
        "compensated": sim.compensated,
        "monitor": sim.monitor,
        "batch_shape": list(sim.batch_shape),
        "steps_done": sim.steps_done,
    }
    # `load` builds an engine of the same settings from the current states (finite
    # ones, also for stopped orbits), then `restore` puts back every bit of its state.
    return meta, {"states": sim.state.reshape(-1, sim.system.dim), "snapshot": sim._engine.snapshot()}


def _rebuild(source: Path, meta: dict[str, Any], arrays: dict[str, np.ndarray]) -> "Simulation":
    from .simulation import Simulation

    sim_meta = meta.get("simulation")
    if not isinstance(sim_meta, dict) or "states" not in arrays or "snapshot" not in arrays:
        raise CheckpointError(f"{source}: the checkpoint holds no simulation")
    if sim_meta.get("keplerfast") != _version():
        warnings.warn(
            f"{source}: written by keplerfast {sim_meta.get('keplerfast')}, read by {_version()}; "
            "the continuation is bit-identical only within one version",
            CheckpointWarning,
            stacklevel=3,
        )
    try:
        system = _catalog.from_record(sim_meta["system"])
        batch = tuple(int(s) for s in sim_meta["batch_shape"])
        sim = Simulation(
            system,
            arrays["states"].reshape(batch + (system.dim,)),
            sim_meta["dt"],
            sim_meta["method"],
            compensated=sim_meta["compensated"],
            monitor=sim_meta["monitor"],
        )
        sim._engine.restore(arrays["snapshot"])
    except (KeyError, TypeError, ValueError) as exc:
        raise CheckpointError(f"{source}: the checkpoint does not rebuild a simulation ({exc})") from None
    if sim.steps_done != sim_meta["steps_done"]:
        raise CheckpointError(
            f"{source}: the engine state is at step {sim.steps_done}, the description says {sim_meta['steps_done']}"
        )
    return sim


def save_simulation(sim: "Simulation", path: str | os.PathLike[str]) -> None:
    meta, arrays = _describe(sim)
    write_file(path, {"kind": "simulation", "simulation": meta}, arrays)


def load_simulation(path: str | os.PathLike[str]) -> "Simulation":
    """The Simulation of a checkpoint (of `Simulation.save`, or of an `integrate` run,
    at the step it was written)."""
    meta, arrays = read_file(path)
    return _rebuild(Path(path), meta, arrays)


# --- integrate runs ------------------------------------------------------------------


def _saved_rows(steps_done: int, save_every: int | None) -> int:
    """Rows of `integrate`'s output filled once `steps_done` steps have run: the
    initial state and one per multiple of `save_every` reached."""
    return 1 if save_every is None else 1 + steps_done // save_every


class RunCheckpoint:
    """Writes an `integrate` run's checkpoints: the simulation, the states saved so
    far and the run's arguments, every `every` steps (and when Ctrl-C stops it)."""

    def __init__(self, path: Any, every: Any, run: dict[str, Any]) -> None:
        self.path = _path("checkpoint", path)
        self.every = check.count("checkpoint_every", every, minimum=1)
        self.run = {**run, "checkpoint_every": self.every}

    def write(self, sim: "Simulation", out: np.ndarray) -> None:
        meta, arrays = _describe(sim)
        rows = _saved_rows(sim.steps_done, self.run["save_every"])
        arrays["saved"] = out[:, :rows]
        write_file(self.path, {"kind": "run", "simulation": meta, "run": self.run}, arrays)


def resume(path: str | os.PathLike[str], *, progress: bool = False, threads: int | None = None) -> "Trajectory":
    """Finishes the `integrate(..., checkpoint=path)` run whose checkpoint is at `path`
    and returns the whole Trajectory, bit for bit that of an uninterrupted run. It keeps
    checkpointing to `path`. `threads` defaults to the run's own setting."""
    from .simulation import _run, _threads, n_saved

    source = _path("path", path)
    meta, arrays = read_file(source)
    if meta.get("kind") != "run":
        raise CheckpointError(
            f"{source}: holds a {meta.get('kind', 'unknown')} checkpoint, not an integrate run "
            "(use kf.Simulation.load for a Simulation.save file)"
        )
    sim = _rebuild(source, meta, arrays)
    try:
        run = meta["run"]
        steps = int(run["steps"])
        save_every = None if run["save_every"] is None else int(run["save_every"])
        writer = RunCheckpoint(source, run["checkpoint_every"], run)
        saved = arrays["saved"]
        run_threads = run["threads"] if threads is None else threads
    except (KeyError, TypeError, ValueError) as exc:
        raise CheckpointError(f"{source}: the checkpoint does not describe a run ({exc})") from None
    rows = _saved_rows(sim.steps_done, save_every)
    if sim.steps_done > steps or saved.shape != (sim.n, rows, sim._engine_dim):
        raise CheckpointError(
            f"{source}: the saved states {saved.shape} do not match a run at step {sim.steps_done} of {steps}"
        )
    out = np.empty((sim.n, n_saved(steps, save_every), sim._engine_dim))
    out[:, :rows] = saved
    # A crash while writing a checkpoint leaves its temporary file behind.
    for stale in source.parent.glob(f".{glob.escape(source.name)}.*.tmp"):
        stale.unlink(missing_ok=True)
    return _run(sim, steps, save_every, out, _threads(run_threads), progress, writer)
