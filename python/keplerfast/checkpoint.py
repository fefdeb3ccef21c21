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

Writers own what they write. A temporary file is named `.{name}.{pid}-{token}.tmp` (the
writer's process id and a random token), so it belongs to one path and one writer. A
writer holds the lock `.{name}.lock` (an `flock`, released by the system when the process
dies) while it writes: `integrate` and `resume` for the whole run, `Simulation.save` for
one write. A second writer on the same path fails at once with `CheckpointBusyError`,
before any work, so neither run is lost. Whoever takes the lock removes the temporary
files its path's dead writers left behind (a crash mid-write), and only those: another
path's files, and files of a live process, are never touched.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import secrets
import struct
import warnings
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any, BinaryIO, Iterator

import numpy as np

from . import _catalog
from .events import Event
from . import _validation as check

if TYPE_CHECKING:
    from ._plan import RunPlan, Setup
    from .simulation import Simulation, Trajectory

FORMAT_VERSION = 1
_MAGIC = b"KEPLERFAST-CHECKPOINT\n"
_HEADER = struct.Struct("<IQ32s")
_LENGTH = struct.Struct("<Q")
_DTYPES = {"<f8": np.dtype("<f8"), "<i8": np.dtype("<i8")}


class CheckpointError(ValueError):
    """A checkpoint file that cannot be resumed: truncated, corrupted, of another
    format version, or not a keplerfast checkpoint at all."""


class CheckpointBusyError(RuntimeError):
    """Another writer (a run, a resume or a save, in this process or another) holds the
    checkpoint path: two writers on one path would overwrite each other's checkpoints."""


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


#: Bytes of a non-contiguous array copied at a time while it is written.
_COPY_BLOCK = 8 << 20


def _pieces(a: np.ndarray) -> Iterator[memoryview]:
    """The bytes of `a` in C order: its own memory when contiguous, else copies of a few
    MB at a time along its first axis (e.g. the filled rows of a run's output), so that
    writing a large array never copies it whole."""
    if a.flags.c_contiguous:
        yield a.reshape(-1).data.cast("B")
        return
    if a.ndim == 0 or a.shape[0] == 0:
        yield np.ascontiguousarray(a).data.cast("B")
        return
    rows = max(1, _COPY_BLOCK // max(a[0].nbytes, 1))
    for start in range(0, a.shape[0], rows):
        yield np.ascontiguousarray(a[start : start + rows]).reshape(-1).data.cast("B")


def write_file(
    path: str | os.PathLike[str], meta: dict[str, Any], arrays: dict[str, np.ndarray], *, lock: "PathLock | None" = None
) -> None:
    """Writes `meta` (JSON-able) and `arrays` atomically to `path`, holding the path's
    lock for the write (or under `lock`, which the caller holds for the path)."""
    target = _path("path", path)
    layout = {}
    payload: list[np.ndarray] = []
    offset = 0
    for name, arr in arrays.items():
        dtype = np.asarray(arr).dtype.newbyteorder("<").str
        if dtype not in _DTYPES:
            raise TypeError(f"checkpoint array {name}: unsupported dtype {np.asarray(arr).dtype}")
        a = np.asarray(arr, dtype=dtype)
        layout[name] = {"dtype": dtype, "shape": list(a.shape), "offset": offset}
        payload.append(a)
        offset += a.nbytes
    text = json.dumps({**meta, "arrays": layout}, allow_nan=True).encode()
    if lock is None:
        with PathLock(target):
            _write_atomically(target, text, payload)
    else:
        _write_atomically(target, text, payload)


def _write_atomically(target: Path, text: bytes, payload: list[np.ndarray]) -> None:
    """One pass over the arrays: the header's digest is written last, over a placeholder."""
    description = _LENGTH.pack(len(text)) + text
    length = len(description) + sum(a.nbytes for a in payload)
    digest = hashlib.sha256(description)
    with atomic_file(target) as f:
        f.write(_MAGIC + _HEADER.pack(FORMAT_VERSION, length, bytes(32)))
        f.write(description)
        for a in payload:
            for piece in _pieces(a):
                digest.update(piece)
                f.write(piece)
        f.seek(0)
        f.write(_MAGIC + _HEADER.pack(FORMAT_VERSION, length, digest.digest()))


@contextmanager
def atomic_file(path: Path) -> Iterator[BinaryIO]:
    """A file to write `path` through: a temporary file in the same directory that
    replaces `path` only once complete and on disk (then the directory entry is synced
    too), so a crash at any moment leaves the old file or the new one."""
    tmp = path.parent / f".{path.name}.{os.getpid()}-{secrets.token_hex(8)}.tmp"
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


#: The rest of a temporary file's name after `.{name}.`: the writer's pid and token.
_TEMP_OWNER = re.compile(r"(?P<pid>[0-9]+)-[0-9a-f]{16}\.tmp")


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process
        return True
    return True


class PathLock:
    """The exclusive right to write one checkpoint path, held through `.{name}.lock`.

    Taking it fails at once with CheckpointBusyError when another writer holds it. Once
    held, temporary files of this path left by writers that died are removed: no live
    writer of the path can be writing them (a live one would hold this lock), and a pid
    that is still alive (a reused pid, a process on another machine sharing the
    directory) keeps its file, at the cost of a stray file, never of a run."""

    def __init__(self, path: Path) -> None:
        import fcntl

        self.path = path
        self._lock_path = path.parent / f".{path.name}.lock"
        while True:
            fd = os.open(self._lock_path, os.O_RDWR | os.O_CREAT, 0o666)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                os.close(fd)
                raise CheckpointBusyError(
                    f"checkpoint: {path} is being written by another run, resume or save (it holds "
                    f"{self._lock_path.name}); give each run its own checkpoint path"
                ) from None
            except BaseException:
                os.close(fd)
                raise
            # The holder before us removes the lock file as it lets go: if it did so after
            # we opened it, our lock is on a file nobody else will see; take a fresh one.
            try:
                same = os.stat(self._lock_path).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)
        self._fd: int | None = fd
        self._remove_dead_writers_files()

    def _remove_dead_writers_files(self) -> None:
        prefix = f".{self.path.name}."
        with os.scandir(self.path.parent) as entries:
            for entry in entries:
                if not entry.name.startswith(prefix):
                    continue
                owner = _TEMP_OWNER.fullmatch(entry.name[len(prefix) :])
                if owner is None:
                    continue
                pid = int(owner["pid"])
                # Our own pid: a file of an earlier process that had it (we hold the lock
                # and are not writing), e.g. a restarted container.
                if pid == os.getpid() or not _alive(pid):
                    Path(entry.path).unlink(missing_ok=True)

    def release(self) -> None:
        if self._fd is None:
            return
        # Unlinked while still held, so the next writer never locks a file about to vanish.
        self._lock_path.unlink(missing_ok=True)
        os.close(self._fd)
        self._fd = None

    def __enter__(self) -> "PathLock":
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()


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
        "events": [e.record() for e in sim._setup.events],
    }
    # `load` builds an engine of the same settings from the current states (finite
    # ones, also for stopped orbits), then `restore` puts back every bit of its state.
    arrays = {"states": sim.state.reshape(-1, sim.system.dim), "snapshot": sim._engine.snapshot()}
    if sim._setup.events:
        # The events met so far (the snapshot holds none: they are taken from the engine).
        found = sim._events()
        arrays.update(
            {"events_orbit": found.orbit, "events_event": found.event, "events_t": found.t, "events_y": found.y}
        )
    return meta, arrays


def _setup_of(source: Path, meta: dict[str, Any], arrays: dict[str, np.ndarray]) -> tuple["Setup", np.ndarray]:
    """The engine settings and the states `(batch..., dim)` a checkpoint rebuilds from."""
    from . import _plan

    sim_meta = meta.get("simulation")
    if not isinstance(sim_meta, dict) or "states" not in arrays or "snapshot" not in arrays:
        raise CheckpointError(f"{source}: the checkpoint holds no simulation")
    try:
        system = _catalog.from_record(sim_meta["system"])
        events = [Event.from_record(e) for e in sim_meta.get("events", [])]
        setup = _plan.setup(
            system, sim_meta["method"], sim_meta["dt"], sim_meta["compensated"], sim_meta["monitor"], events
        )
        batch = tuple(int(s) for s in sim_meta["batch_shape"])
        states = check.state_array("states", arrays["states"].reshape(batch + (system.dim,)), system.dim)
    except (KeyError, TypeError, ValueError) as exc:
        raise CheckpointError(f"{source}: the checkpoint does not rebuild a simulation ({exc})") from None
    return setup, states


def _rebuild(source: Path, meta: dict[str, Any], arrays: dict[str, np.ndarray]) -> "Simulation":
    """The Simulation of a checkpoint whose memory the caller has counted."""
    from .simulation import Simulation

    setup, states = _setup_of(source, meta, arrays)
    sim_meta = meta["simulation"]
    if sim_meta.get("keplerfast") != _version():
        warnings.warn(
            f"{source}: written by keplerfast {sim_meta.get('keplerfast')}, read by {_version()}; "
            "the continuation is bit-identical only within one version",
            CheckpointWarning,
            stacklevel=3,
        )
    try:
        sim = Simulation.__new__(Simulation)
        sim._start(setup, states)
        sim._engine.restore(arrays["snapshot"])
        if setup.events:
            found = tuple(arrays[f"events_{name}"] for name in ("orbit", "event", "t", "y"))
            if found[3].shape != (found[2].size, setup.system.dim):
                raise ValueError("the events' states do not match the system")
            sim._found = [found]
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
    from . import _plan

    source = _path("path", path)
    meta, arrays = read_file(source)
    setup, states = _setup_of(source, meta, arrays)
    _plan.Footprint(_plan.engine_footprint(setup, states)).check(
        _plan.default_memory_limit(), _plan.DEFAULT_LIMIT, "this machine cannot hold the simulation"
    )
    return _rebuild(source, meta, arrays)


# --- integrate runs ------------------------------------------------------------------


class RunCheckpoint:
    """Writes an `integrate` run's checkpoints: the simulation, the states saved so far
    and the run's plan, every `plan.checkpoint_every` steps (and when Ctrl-C stops it).
    Holds the path's lock from its creation to `close()`."""

    def __init__(self, plan: "RunPlan", lock: PathLock | None = None) -> None:
        assert plan.checkpoint is not None and plan.checkpoint_every is not None
        self.plan = plan
        self.path = plan.checkpoint
        self._lock = PathLock(self.path) if lock is None else lock
        self.every: int = plan.checkpoint_every

    def next_step(self, done: int) -> int:
        """The step of the next checkpoint after step `done`."""
        return done - done % self.every + self.every

    def write(self, sim: "Simulation", out: np.ndarray) -> None:
        meta, arrays = _describe(sim)
        arrays["saved"] = out[:, : self.plan.schedule.rows_filled(sim.steps_done)]
        write_file(self.path, {"kind": "run", "simulation": meta, "run": self.plan.record()}, arrays, lock=self._lock)

    def close(self) -> None:
        self._lock.release()


def resume(path: str | os.PathLike[str], *, progress: bool = False, threads: int | None = None) -> "Trajectory":
    """Finishes the `integrate(..., checkpoint=path)` run whose checkpoint is at `path`
    and returns the whole Trajectory, bit for bit that of an uninterrupted run. It keeps
    checkpointing to `path` (and raises CheckpointBusyError, before any work, while
    another run, resume or save writes it). `threads` defaults to the run's own setting."""
    from ._plan import RunPlan
    from .simulation import _run

    source = _path("path", path)
    RunPlan.make(0, threads=threads, progress=progress)  # bad options change nothing on disk
    lock = PathLock(source)
    try:
        meta, arrays = read_file(source)
        if meta.get("kind") != "run":
            raise CheckpointError(
                f"{source}: holds a {meta.get('kind', 'unknown')} checkpoint, not an integrate run "
                "(use kf.Simulation.load for a Simulation.save file)"
            )
        try:
            plan = RunPlan.from_record(meta["run"], source, threads=threads, progress=progress)
            saved = None if "store" in meta else arrays.pop("saved")
        except (KeyError, TypeError, ValueError) as exc:
            raise CheckpointError(f"{source}: the checkpoint does not describe a run ({exc})") from None
        setup, states = _setup_of(source, meta, arrays)
        if "store" in meta:
            # A run into a Zarr store: the checkpoint holds no states, the store has them.
            from . import store

            return store.resume(source, meta, arrays, setup, states, plan, lock)
        plan.check_memory(setup, states)
        sim = _rebuild(source, meta, arrays)
        del states, arrays
        rows = plan.schedule.rows_filled(sim.steps_done)
        if sim.steps_done > plan.steps or saved.shape != (sim.n, rows, sim._engine_dim):
            raise CheckpointError(
                f"{source}: the saved states {saved.shape} do not match a run at step {sim.steps_done} of {plan.steps}"
            )
        out = np.empty((sim.n, plan.schedule.rows, sim._engine_dim))
        out[:, :rows] = saved
        del saved
        return _run(sim, plan, out, RunCheckpoint(plan, lock))
    finally:
        lock.release()
