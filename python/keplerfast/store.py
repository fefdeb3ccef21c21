"""Runs whose saved states go to disk as they are made: `integrate(..., out="run.zarr")`
writes a Zarr (v3) store chunk by chunk while the run goes (the `zarr` extra:
`pip install "keplerfast[zarr]"`), so the output may be larger than memory; `kf.open(path)`
gives back its Trajectory, whose `y` reads from disk as it is sliced.

The store, format "keplerfast-store" version 1, is a Zarr group:

| array | shape | chunks | what |
|---|---|---|---|
| `y` | `(n, n_saved, dim)` (`(n_saved, dim)` for a lone state) | orbits × rows × dim | the saved states |
| `t` | `(n_saved,)`, or as `y` without `dim` for a time-transformed method | rows | the times of the saved states |
| `final` | `(n, dim)` | | the final states |
| `status` | `(n,)` uint8 | | index into the group's `status_names` |
| `stop_step` | `(n,)` int64 | | steps each orbit completed |
| `max_energy_error`, `max_angular_momentum_error` | `(n,)` | | with `monitor=True` |
| `events/orbit`, `events/event`, `events/t`, `events/y` | `(k,)`, `(k,)`, `(k,)`, `(k, dim)` | | with `events=`: the events met, appended as the run meets them |

With `t_eval=times`, row i of `y` is the state at `times[i]` and `t` is `times`; rows are
written as the run passes their times (one window of rows at a time, as for `save_every`).
The events are appended in the order the engine hands them over (by orbit within each
engine call); `kf.open` sorts them as `integrate` does (by orbit, then in the order met).
Under `keplerfast.dask`, each worker appends to its region's own `region_events/<first
orbit>/*` arrays, which the completing task gathers into `events/*` and removes.

The group's attributes describe the run (system, method, dt, steps, save_every,
compensated, monitor, batch shape, the events watched, whether `t` holds chosen times),
name it by a random `run_id`, and say how many rows and events are committed and whether
it is `complete`. A run writes one window of `chunk_rows` rows
(all orbits) at a time, so it holds the engine and one window, whatever the output's
size. With `checkpoint=`, each checkpoint holds the engine state and the rows committed
so far (at chunk boundaries, so no later write touches a committed chunk; zarr's local
store also replaces each chunk file atomically), never the states themselves; `kf.resume(checkpoint)` reopens the store, writes from the committed
row on, and finishes it bit for bit as an uninterrupted run would have. Arrays read
back with `zarr.open_group(path)["y"]` or `dask.array.from_zarr(path, component="y")`.
"""

from __future__ import annotations

import dataclasses
import os
import secrets
import shutil
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING, Any, Iterator

import numpy as np

from . import _catalog, _core, _plan
from ._plan import EngineCall, RunPlan, SaveSchedule, Setup, TimeSchedule

if TYPE_CHECKING:
    from .checkpoint import PathLock
    from .simulation import Simulation, Trajectory

FORMAT = "keplerfast-store"
VERSION = 1
#: The bytes one window of rows (all orbits of the call) aims at.
WINDOW_BYTES = 64 << 20
#: The bytes a chunk of `y` aims at: large enough for fast writes, small enough to read.
CHUNK_BYTES = 16 << 20
#: Events per chunk of the `events/*` arrays.
EVENT_CHUNK = 1 << 16
#: The event arrays, in the order `Engine.take_events` returns them.
EVENT_FIELDS = ("orbit", "event", "t", "y")


class StoreError(ValueError):
    """A store path that cannot be used: not a keplerfast store, another run's store,
    incomplete, or in a place that cannot be written."""


def _zarr() -> Any:
    try:
        import zarr
    except ImportError:
        raise ImportError(
            'out= (a Zarr store) needs zarr: pip install "keplerfast[zarr]" (in a source checkout: pip install ".[zarr]")'
        ) from None
    return zarr


def _path(value: Any, name: str = "out") -> Path:
    if not isinstance(value, (str, os.PathLike)):
        raise TypeError(f"{name}: expected a path for the Zarr store (str or os.PathLike), got {value!r}")
    return Path(value)


def _lock(path: Path) -> "PathLock":
    """The exclusive right to write the store at `path` (the lock file beside it)."""
    from .checkpoint import CheckpointBusyError, PathLock

    try:
        return PathLock(path)
    except CheckpointBusyError:
        raise StoreError(f"out: {path} is being written by another run; give each run its own store") from None


def _attrs_of(path: Path) -> dict[str, Any] | None:
    """The group attributes of a keplerfast store at `path`, None when it is none."""
    if not (path / "zarr.json").is_file():
        return None
    try:
        attrs = dict(_zarr().open_group(store=str(path), mode="r").attrs)
    except Exception:  # any unreadable or foreign metadata: not ours
        return None
    return attrs if attrs.get("format") == FORMAT else None


def check_target(value: Any) -> Path:
    """The store path `out` after checking, before any work, that a run may write it: its
    directory exists and is writable, and it is absent or a keplerfast store (which the
    run replaces); anything else is refused and left untouched."""
    path = _check_directory(value)
    _check_existing(path)
    return path


def _check_directory(value: Any) -> Path:
    path = _path(value)
    _zarr()
    parent = path.absolute().parent
    if not parent.is_dir():
        raise StoreError(f"out: {path}: the directory {parent} does not exist")
    try:
        # A real write, not os.access: root passes that test on a read-only mount.
        os.rmdir(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".probe", dir=parent))
    except OSError as exc:
        raise StoreError(f"out: {path}: the directory {parent} cannot be written ({exc.strerror})") from None
    return path


def _check_existing(path: Path) -> None:
    if path.exists() or path.is_symlink():
        if not path.is_dir() or _attrs_of(path) is None:
            raise StoreError(f"out: {path} exists and is not a keplerfast store; nothing was written (remove it or choose another path)")
        if not os.access(path, os.W_OK | os.X_OK):
            raise StoreError(f"out: {path}: the store cannot be written")


# --- layout --------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Layout:
    """The shapes and chunks of a run's store."""

    batch: tuple[int, ...]   # () or (n,)
    rows: int
    dim: int
    time_transformed: bool
    chunk_rows: int
    chunk_orbits: int

    @classmethod
    def of(cls, s: Setup, batch: tuple[int, ...], rows: int, chunk_orbits: int | None = None) -> "Layout":
        if len(batch) > 1:
            raise ValueError(f"out: a store holds a lone state or a flat batch (n, dim); reshape y0 {batch + (s.system.dim,)} to (n, dim)")
        n = int(np.prod(batch, dtype=np.int64))
        width = max(1, n) * s.engine_dim * 8
        chunk_rows = int(max(1, min(rows, WINDOW_BYTES // width)))
        orbits = n if chunk_orbits is None else chunk_orbits
        fit = max(1, CHUNK_BYTES // (chunk_rows * s.system.dim * 8))
        return cls(batch, rows, s.system.dim, s.time_transformed, chunk_rows, max(1, min(orbits, fit, max(n, 1))))

    def chunks(self, *tail: int) -> tuple[int, ...]:
        return ((self.chunk_orbits,) if self.batch else ()) + tail


def _create(path: Path, s: Setup, plan: RunPlan, layout: Layout) -> tuple[Any, str]:
    """A new, empty store for the run (replacing a keplerfast store already there)."""
    zarr = _zarr()
    if path.exists():
        shutil.rmtree(path)
    run_id = secrets.token_hex(16)
    root = zarr.open_group(store=str(path), mode="w-", zarr_format=3)
    b, rows, dim = layout.batch, layout.rows, layout.dim
    root.create_array("y", shape=b + (rows, dim), chunks=layout.chunks(layout.chunk_rows, dim), dtype="float64",
                      compressors=None, fill_value=np.nan)
    root.create_array("t", shape=(b + (rows,)) if layout.time_transformed else (rows,),
                      chunks=layout.chunks(layout.chunk_rows) if layout.time_transformed else (max(1, min(rows, 1 << 20)),),
                      dtype="float64", compressors=None, fill_value=np.nan)
    root.create_array("final", shape=b + (dim,), chunks=layout.chunks(dim), dtype="float64", fill_value=np.nan)
    for name, dtype in (("status", "uint8"), ("stop_step", "int64")):
        root.create_array(name, shape=b, chunks=layout.chunks(), dtype=dtype, fill_value=0)
    if s.monitor:
        for name in ("max_energy_error", "max_angular_momentum_error"):
            root.create_array(name, shape=b, chunks=layout.chunks(), dtype="float64", fill_value=np.nan)
    if s.events:
        _create_events(root, "events", dim)
    timed = isinstance(plan.schedule, TimeSchedule)
    if timed:
        root["t"][:] = plan.schedule.times
    root.attrs.update({
        "format": FORMAT,
        "format_version": VERSION,
        "run_id": run_id,
        "keplerfast": _version(),
        "system": _catalog.to_record(s.system),
        "method": s.method,
        "dt": s.dt,
        "compensated": s.compensated,
        "monitor": s.monitor,
        "steps": plan.steps,
        "save_every": plan.schedule.every,
        "batch_shape": list(b),
        "chunk_rows": layout.chunk_rows,
        "status_names": list(_core.STATUS_NAMES),
        "events": [e.record() for e in s.events],
        "t_eval": timed,
        "rows_committed": 0,
        "events_committed": 0,
        "steps_done": 0,
        "complete": False,
        "interrupted": False,
    })
    return root, run_id


def _create_events(root: Any, name: str, dim: int) -> None:
    """Empty event arrays (`EVENT_FIELDS`) in a new group `name` of `root`."""
    group = root.create_group(name)
    for field in EVENT_FIELDS:
        shape, chunks = ((0, dim), (EVENT_CHUNK // 8, dim)) if field == "y" else ((0,), (EVENT_CHUNK,))
        group.create_array(field, shape=shape, chunks=chunks, dtype="float64" if field in ("t", "y") else "int64",
                           fill_value=np.nan if field in ("t", "y") else 0)


def region_events(first: int) -> str:
    """The group where the worker writing the orbits from `first` on appends its events
    (workers never append to one array), until `complete_shared` gathers them."""
    return f"region_events/{first}"


def _version() -> str:
    import keplerfast

    return keplerfast.__version__


# --- the run -------------------------------------------------------------------------------


class _Window:
    """The save schedule of one window of rows [base, base + chunk_rows): the run's own
    schedule up to step `steps`, its rows counted from `base` (py's `_drive` reads only
    `steps`, `every` and `calls`)."""

    def __init__(self, schedule: SaveSchedule, steps: int, base: int) -> None:
        self._schedule = schedule
        self.steps = steps
        self.every = schedule.every
        self._base = base

    def calls(self, done: int, end: int) -> Iterator[EngineCall]:
        for call in self._schedule.calls(done, end):
            yield dataclasses.replace(call, row=call.row - self._base) if call.save_every else call


class Writer:
    """Writes one run's rows into the orbits [first, first + n) of a store."""

    def __init__(self, root: Any, layout: Layout, first: int = 0, whole: bool = True) -> None:
        self.root = root
        self.layout = layout
        self.first = first
        #: False for one of many workers writing a region: the group's attributes and the
        #: shared arrays (t, the store's completion) are then the caller's to write, and
        #: the events go to the region's own arrays (`region_events`), gathered at the end.
        self.whole = whole
        self.events = "events" if whole else region_events(first)
        #: Events appended to the store so far.
        self.events_committed = 0

    def append_events(self, sim: "Simulation") -> None:
        """Appends the events `sim` met since the last call to the store (and forgets
        them, so that memory holds none between engine calls)."""
        if not sim._setup.events:
            return
        sim._take_events()
        parts, sim._found = sim._found, []
        parts = [p for p in parts if len(p[2])]
        if not parts:
            return
        dim = self.layout.dim
        values = {
            "orbit": np.concatenate([p[0] for p in parts]).astype(np.int64) + self.first,
            "event": np.concatenate([p[1] for p in parts]).astype(np.int64),
            "t": np.concatenate([p[2] for p in parts]).astype(np.float64),
            "y": np.concatenate([np.asarray(p[3], dtype=np.float64)[:, :dim] for p in parts]),
        }
        group = self.root[self.events]
        for name in EVENT_FIELDS:
            group[name].append(values[name], axis=0)
        self.events_committed += len(values["t"])

    def truncate_events(self, count: int) -> None:
        """Cuts the event arrays to their first `count` events (a resumed run finds the
        rest again)."""
        group = self.root["events"]
        for name in EVENT_FIELDS:
            arr = group[name]
            arr.resize((count,) + tuple(arr.shape[1:]))
        self.events_committed = count

    def commit(self, rows: int, steps_done: int) -> None:
        """Records rows [0, rows) and the events appended so far as committed."""
        if self.whole:
            self.root.attrs.update({"rows_committed": rows, "steps_done": steps_done,
                                    "events_committed": self.events_committed})

    def _orbits(self, n: int) -> tuple[slice, ...]:
        return (slice(self.first, self.first + n),) if self.layout.batch else ()

    def rows(self, block: np.ndarray, start: int) -> None:
        """Writes `block` `(n, k, engine_dim)` as rows [start, start + k)."""
        n, k = block.shape[:2]
        where = self._orbits(n) + (slice(start, start + k),)
        dim = self.layout.dim
        self.root["y"][where] = block[..., :dim] if self.layout.batch else block[0, :, :dim]
        if self.layout.time_transformed:
            self.root["t"][where] = block[..., dim] if self.layout.batch else block[0, :, dim]

    def row(self, index: int, n: int) -> np.ndarray:
        """Row `index` of this writer's n orbits as `(n, engine_dim)` (t appended for a
        time-transformed method)."""
        where = self._orbits(n) + (index,)
        y = np.asarray(self.root["y"][where]).reshape(-1, self.layout.dim)
        if not self.layout.time_transformed:
            return y
        return np.concatenate([y, np.asarray(self.root["t"][where]).reshape(-1, 1)], axis=1)


def integrate(s: Setup, plan: RunPlan, raw: np.ndarray, out: Any) -> "Trajectory":
    """`kf.integrate(..., out=path)`: checks the path and the memory a window of rows
    needs, then runs the states `raw` (checked by `check.state_array`) under `plan`,
    writing their saved states into a new store at `out`."""
    from .simulation import Simulation

    path = _check_directory(out)
    batch = raw.shape[:-1]
    layout = Layout.of(s, batch, plan.schedule.rows)
    check_memory(s, raw, layout, plan)
    # Locked before the path is judged, so a live run's store is never taken for foreign.
    writing = _lock(path)
    checkpoint = None
    try:
        _check_existing(path)
        sim = Simulation.__new__(Simulation)
        sim._start(s, raw)
        checkpoint = None if plan.checkpoint is None else StoreCheckpoint(plan)
        root, run_id = _create(path, s, plan, layout)
        writer = Writer(root, layout)
        committed = 0
        if isinstance(plan.schedule, SaveSchedule) and plan.schedule.every is None:
            # Two rows, the initial and the final state: the first is committed at once.
            writer.rows(sim._engine.states()[:, None, :], 0)
            committed = 1
        if checkpoint is not None:
            checkpoint.bind(path, run_id)
            checkpoint.write(sim, committed, writer.events_committed)
        return run(sim, plan, path, writer, committed, checkpoint)
    finally:
        if checkpoint is not None:
            checkpoint.close()
        writing.release()


def check_memory(s: Setup, states: np.ndarray, layout: Layout, plan: RunPlan) -> None:
    """What a store run holds: the engine's build, one window of rows, the states read
    back; refused before any work when over the limit (the output itself is on disk)."""
    n = states.size // s.system.dim
    parts = {**_plan.engine_footprint(s, states),
             "one window of rows": n * layout.chunk_rows * s.engine_dim * 8,
             "working copies": 2 * n * s.engine_dim * 8}
    _plan.Footprint(parts).check(plan.memory_limit, "max_output_bytes", "integrate fewer orbits per call")


def run(sim: "Simulation", plan: RunPlan, path: Path, writer: Writer, committed: int,
        checkpoint: "StoreCheckpoint | None" = None) -> "Trajectory":
    """Drives `sim` to `plan.steps`, one window of rows at a time from row `committed`,
    and finishes the store; returns its Trajectory. Warns, as `integrate` does, of
    orbits whose energy wandered off (`simulation.warn_energy_drift`)."""
    from .simulation import warn_energy_drift

    dim = sim.system.dim
    start = sim._engine.states()[:, :dim]
    traj = _run_windows(sim, plan, path, writer, committed, checkpoint)
    ok = sim._engine.statuses()[0] == _core.STATUS_NAMES.index("ok")
    warn_energy_drift(sim.system, start, sim._engine.states()[:, :dim], ok, sim.dt)
    return traj


def _run_windows(sim: "Simulation", plan: RunPlan, path: Path, writer: Writer, committed: int,
                 checkpoint: "StoreCheckpoint | None" = None) -> "Trajectory":
    from .simulation import _drive, _progress_bar

    schedule = plan.schedule
    if isinstance(schedule, TimeSchedule):
        return _run_timed(sim, plan, path, writer, committed, checkpoint)
    k = schedule.every
    width = writer.layout.chunk_rows
    buffer = np.empty((sim.n, width, sim._engine_dim))
    base = committed
    if k is not None and sim.steps_done % k == 0 and sim.steps_done // k == base:
        # The current state is the window's first row (at the start, or resumed there).
        buffer[:, 0] = sim._engine.states()
    bar = _progress_bar(plan.steps, sim.steps_done) if plan.progress else None
    interrupted = False
    try:
        while sim.steps_done < plan.steps:
            if k is None:
                end = plan.steps if checkpoint is None else min(plan.steps, checkpoint.next_step(sim.steps_done))
                _drive(sim, _Window(schedule, end, base), buffer, plan.threads, bar)
                writer.append_events(sim)
                writer.commit(base, sim.steps_done)
                if checkpoint is not None and sim.steps_done >= checkpoint.due:
                    checkpoint.write(sim, base, writer.events_committed)
                continue
            # A window ends on a chunk boundary, so no later write touches a committed chunk.
            end = min(plan.steps, (base + width - 1) * k)
            _drive(sim, _Window(schedule, end, base), buffer, plan.threads, bar)
            writer.append_events(sim)
            filled = schedule.rows_filled(sim.steps_done) - base
            if filled >= width:
                writer.rows(buffer[:, :width], base)
                base += width
                writer.commit(base, sim.steps_done)
                if checkpoint is not None and sim.steps_done >= checkpoint.due:
                    checkpoint.write(sim, base, writer.events_committed)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        if bar is not None:
            bar(None)
    done = sim.steps_done
    filled = schedule.rows_filled(done) - base
    if filled > 0 and k is not None:
        writer.rows(buffer[:, :filled], base)
    writer.append_events(sim)
    if interrupted and checkpoint is not None:
        checkpoint.write(sim, base + max(filled, 0), writer.events_committed)
    return _finish(sim, plan, path, writer, interrupted)


def point_steps(times: np.ndarray, dt: float) -> np.ndarray:
    """The step before each chosen time, as the engine takes it (`EventPlan::set_times`):
    the state after that many steps, then a sub-step of (t − step·dt)/dt in [0, 1)."""
    step = np.floor(times / dt)
    while True:
        back = (step > 0) & ((times - step * dt) / dt < 0.0)
        if not back.any():
            break
        step[back] -= 1
    while True:
        ahead = (times - step * dt) / dt >= 1.0
        if not ahead.any():
            break
        step[ahead] += 1
    return step.astype(np.int64)


def _run_timed(sim: "Simulation", plan: RunPlan, path: Path, writer: Writer, committed: int,
               checkpoint: "StoreCheckpoint | None") -> "Trajectory":
    """`run` for chosen output times: one window of rows at a time, the engine given the
    window's times, run to the step of the window's last one (so that no later time is
    passed unwritten), the rows whose step is reached committed."""
    from .simulation import _drive, _progress_bar

    schedule = plan.schedule
    assert isinstance(schedule, TimeSchedule)
    times, rows = schedule.times, schedule.rows
    steps_of = point_steps(times, sim.dt)
    width = writer.layout.chunk_rows
    buffer = np.empty((sim.n, width, sim._engine_dim))
    base = committed
    bar = _progress_bar(plan.steps, sim.steps_done) if plan.progress else None
    interrupted = False

    def commit() -> None:
        nonlocal base
        filled = int(np.count_nonzero(steps_of[base:base + width] <= sim.steps_done))
        writer.rows(buffer[:, :filled], base)
        base += filled
        writer.append_events(sim)
        writer.commit(base, sim.steps_done)

    try:
        while True:
            window = slice(base, min(base + width, rows))
            sim._engine.set_output_times(times[window])
            target = plan.steps if window.start == window.stop else int(steps_of[window.stop - 1])
            if checkpoint is not None:
                target = min(target, checkpoint.next_step(sim.steps_done))
            if target == sim.steps_done:
                # The window's times at this very step: a call of no steps writes them.
                sim._advance(EngineCall(0, 0, 0), buffer, plan.threads)
            else:
                _drive(sim, TimeSchedule(target, times[window], sim.dt), buffer, plan.threads, bar)
            commit()
            if checkpoint is not None and sim.steps_done >= checkpoint.due:
                checkpoint.write(sim, base, writer.events_committed)
            if base >= rows and sim.steps_done >= plan.steps:
                break
    except KeyboardInterrupt:
        interrupted = True
        commit()
        if checkpoint is not None:
            checkpoint.write(sim, base, writer.events_committed)
    finally:
        if bar is not None:
            bar(None)
    return _finish_timed(sim, plan, path, writer, steps_of, interrupted)


def _finish_timed(sim: "Simulation", plan: RunPlan, path: Path, writer: Writer, steps_of: np.ndarray,
                  interrupted: bool) -> "Trajectory | None":
    """`_finish` for chosen output times: the per-orbit results; a stopped orbit's rows
    after its stop made NaN (those of the step it stopped in were written before the stop
    was known: an event's step is located after the rows at its start are written)."""
    root, layout = writer.root, writer.layout
    current = sim._engine.states()
    status_codes, stops = sim._engine.statuses()
    stop_step = stops.astype(np.int64)
    _write_results(sim, writer, current, status_codes, stop_step)
    names = np.array(_core.STATUS_NAMES)[status_codes]
    stopped = np.flatnonzero(names != "ok")
    if stopped.size:
        times = plan.schedule.times
        end = stop_step[stopped] * sim.dt
        at_event = names[stopped] == "event"
        if at_event.any():
            ev = _read_events(root, layout.dim, writer.first, len(stop_step), group=writer.events)
            last = {int(o): float(t) for o, t in zip(ev[0], ev[2])}  # each orbit's last event (run order)
            end[at_event] = [last[writer.first + int(i)] for i in stopped[at_event]]
        direction = 1.0 if sim.dt > 0 else -1.0
        for i, stop, e in zip(stopped, stop_step[stopped], end):
            # Only rows of the step the orbit stopped in can hold a state past its stop.
            lo, hi = np.searchsorted(steps_of, [stop, stop + 1])
            after = lo + np.flatnonzero(direction * (times[lo:hi] - e) > 0)
            if after.size:
                where = ((slice(writer.first + int(i), writer.first + int(i) + 1),) if layout.batch else ()) + (
                    slice(int(after[0]), int(after[-1]) + 1),)
                root["y"][where] = np.nan
    if not writer.whole:
        return None
    root.attrs.update({"rows_committed": int(np.count_nonzero(steps_of <= sim.steps_done)), "steps_done": sim.steps_done,
                       "events_committed": writer.events_committed, "complete": not interrupted,
                       "interrupted": interrupted})
    traj, _ = read(path, allow_interrupted=True)
    return traj


def _write_results(sim: "Simulation", writer: Writer, current: np.ndarray, status_codes: np.ndarray,
                   stop_step: np.ndarray) -> None:
    """final, status, stop_step and the monitor's maxima of the writer's orbits."""
    root, layout = writer.root, writer.layout
    orbits = writer._orbits(len(stop_step))
    dim = layout.dim
    root["final"][orbits] = current[:, :dim] if layout.batch else current[0, :dim]
    root["status"][orbits] = status_codes.astype(np.uint8) if layout.batch else np.uint8(status_codes[0])
    root["stop_step"][orbits] = stop_step if layout.batch else stop_step[0]
    monitored = sim._engine.monitor()
    if monitored is not None:
        for name, values in zip(("max_energy_error", "max_angular_momentum_error"), monitored):
            root[name][orbits] = values if layout.batch else values[0]


def _read_events(root: Any, dim: int, first: int = 0, n: int | None = None,
                 group: str = "events") -> tuple[np.ndarray, ...]:
    """The events (orbit, event, t, y) of the store's `group` in the order appended, those
    of orbits [first, first + n) when n is given."""
    values = tuple(np.asarray(root[group][name][...]) for name in EVENT_FIELDS)
    if n is None:
        return values
    keep = (values[0] >= first) & (values[0] < first + n)
    return tuple(v[keep] for v in values)


def _finish(sim: "Simulation", plan: RunPlan, path: Path, writer: Writer, interrupted: bool) -> "Trajectory | None":
    """The last row, the per-orbit results and the times; marks the store complete."""
    schedule, root, layout = plan.schedule, writer.root, writer.layout
    done = sim.steps_done
    k = schedule.every
    steps_kept = schedule.step_numbers(done)
    last = len(steps_kept) - 1
    current = sim._engine.states()
    row = current.copy() if (k is None or done % k) else writer.row(last, sim.n)
    status_codes, stops = sim._engine.statuses()
    stop_step = stops.astype(np.int64)
    if done > 0:
        # The last row came from the current state; an orbit that stopped has no state
        # then, except at a terminal event: its last row is the state there.
        at_event = np.array(_core.STATUS_NAMES)[status_codes] == "event"
        row[(stop_step < done) & ~at_event] = np.nan
        row[at_event] = current[at_event]
    writer.rows(row[:, None, :], last)
    if writer.whole and (interrupted or len(steps_kept) < layout.rows):
        for name in ("y", "t"):
            arr = root[name]
            shape = list(arr.shape)
            axis = len(layout.batch) if name == "y" or layout.time_transformed else 0
            shape[axis] = len(steps_kept)
            arr.resize(tuple(shape))
    _write_results(sim, writer, current, status_codes, stop_step)
    if not writer.whole:
        return None
    if not layout.time_transformed:
        root["t"][:] = np.multiply(steps_kept, sim.dt, dtype=np.float64)
    root.attrs.update({"rows_committed": len(steps_kept), "steps_done": done,
                       "events_committed": writer.events_committed, "complete": not interrupted,
                       "interrupted": interrupted})
    traj, _ = read(path, allow_interrupted=True)
    return traj


# --- many workers, one store ---------------------------------------------------------------


def create_shared(s: Setup, plan: RunPlan, chunks: tuple[int, ...], out: Any) -> Path:
    """A store for `keplerfast.dask.integrate(..., out=path)`: orbits chunked so that each
    Dask chunk of `chunks` (orbits per block) is a whole number of store chunks, so the
    workers never write the same chunk."""
    path = check_target(out)
    n = sum(chunks)
    aligned = int(np.gcd.reduce(np.array(chunks[:-1] or chunks, dtype=np.int64)))
    layout = Layout.of(s, (max(chunks),), plan.schedule.rows)
    fit = layout.chunk_orbits
    per_chunk = max(d for d in range(1, min(aligned, fit) + 1) if aligned % d == 0)
    layout = dataclasses.replace(layout, batch=(n,), chunk_orbits=per_chunk)
    root, _ = _create(path, s, plan, layout)
    if isinstance(plan.schedule, SaveSchedule) and not layout.time_transformed:
        root["t"][:] = np.multiply(plan.schedule.step_numbers(), s.dt, dtype=np.float64)
    if s.events:
        # Made here, before any worker starts, so that no two workers touch one group.
        root.create_group("region_events")
        for first in np.cumsum((0,) + chunks[:-1]):
            _create_events(root, region_events(int(first)), layout.dim)
    return path


def write_region(block: np.ndarray, s: Setup, plan: RunPlan, path: str, first: int) -> int:
    """Integrates the orbits `block` `(b, dim)` and writes them as the store's orbits
    [first, first + b); returns b. Run by each Dask task."""
    from .simulation import Simulation

    root = _zarr().open_group(store=path, mode="r+")
    layout = dataclasses.replace(Layout.of(s, (len(block),), plan.schedule.rows),
                                 batch=(root["y"].shape[0],), chunk_rows=int(root.attrs["chunk_rows"]))
    sim = Simulation.__new__(Simulation)
    sim._start(s, block)
    writer = Writer(root, layout, first=first, whole=False)
    committed = 0
    if isinstance(plan.schedule, SaveSchedule) and plan.schedule.every is None:
        writer.rows(sim._engine.states()[:, None, :], 0)
        committed = 1
    run(sim, plan, Path(path), writer, committed)
    return len(block)


def complete_shared(path: str, steps: int, written: list[int]) -> str:
    """Marks a shared store finished once every region is written, with the regions'
    events gathered into `events/*` (in the order of the orbits, each region's as its
    worker appended them: by orbit within each engine call, as one process appends)."""
    root = _zarr().open_group(store=path, mode="r+")
    committed = 0
    if "region_events" in root:
        group = root["events"]
        for first in np.cumsum([0] + list(written[:-1])):
            part = root[region_events(int(first))]
            count = part["t"].shape[0]
            # A bounded slice at a time, so that the gathering task holds no region whole.
            for start in range(0, count, EVENT_CHUNK):
                for name in EVENT_FIELDS:
                    group[name].append(np.asarray(part[name][start:start + EVENT_CHUNK]), axis=0)
            committed += count
        del root["region_events"]
    root.attrs.update({"rows_committed": int(root["y"].shape[1]), "steps_done": steps, "complete": True,
                       "orbits_written": int(sum(written)), "events_committed": committed})
    return path


# --- checkpoints -----------------------------------------------------------------------------


class StoreCheckpoint:
    """A run's checkpoint beside its store: the simulation (engine state) and the number
    of rows committed to the store, O(orbits) bytes whatever the output's size."""

    def __init__(self, plan: RunPlan, lock: "PathLock | None" = None) -> None:
        from .checkpoint import PathLock

        assert plan.checkpoint is not None and plan.checkpoint_every is not None
        self.plan = plan
        self.path = plan.checkpoint
        self.every: int = plan.checkpoint_every
        self._lock = PathLock(self.path) if lock is None else lock
        self.store: dict[str, Any] = {}
        self.due = 0

    def bind(self, path: Path, run_id: str) -> None:
        self.store = {"path": str(path.absolute()), "run_id": run_id}

    def next_step(self, done: int) -> int:
        return done - done % self.every + self.every

    def write(self, sim: "Simulation", committed: int, events: int = 0) -> None:
        """A checkpoint of `sim` whose store holds `committed` rows and `events` events
        (the events are in the store, so the simulation is written holding none)."""
        from .checkpoint import _describe, write_file

        meta, arrays = _describe(sim)
        record = {"kind": "run", "simulation": meta, "run": self.plan.record(),
                  "store": {**self.store, "rows_committed": committed, "events_committed": events}}
        write_file(self.path, record, arrays, lock=self._lock)
        self.due = self.next_step(sim.steps_done)

    def close(self) -> None:
        self._lock.release()


def resume(source: Path, meta: dict[str, Any], arrays: dict[str, np.ndarray], s: Setup, states: np.ndarray,
           plan: RunPlan, lock: "PathLock") -> "Trajectory":
    """Finishes the store run checkpointed at `source` (`kf.resume` calls this when the
    checkpoint names a store), after checking that the store is that run's."""
    from .checkpoint import _rebuild

    zarr = _zarr()
    record = meta.get("store")
    if not isinstance(record, dict) or not isinstance(record.get("path"), str):
        raise StoreError(f"{source}: the checkpoint names no store")
    path = Path(record["path"])
    attrs = _attrs_of(path)
    if attrs is None:
        raise StoreError(f"{source}: its store {path} is missing or not a keplerfast store")
    if attrs.get("run_id") != record.get("run_id"):
        raise StoreError(f"{source}: the store {path} belongs to another run (its run_id differs); "
                         "nothing was written")
    if not os.access(path, os.W_OK | os.X_OK):
        raise StoreError(f"{source}: its store {path} cannot be written")
    writing = _lock(path)
    try:
        return _resume(source, meta, arrays, s, states, plan, lock, record, attrs, path)
    finally:
        writing.release()


def _resume(source: Path, meta: dict[str, Any], arrays: dict[str, np.ndarray], s: Setup, states: np.ndarray,
            plan: RunPlan, lock: "PathLock", record: dict[str, Any], attrs: dict[str, Any], path: Path) -> "Trajectory":
    from .checkpoint import _rebuild

    zarr = _zarr()
    committed = int(record["rows_committed"])
    root = zarr.open_group(store=str(path), mode="r+")
    layout = Layout.of(s, states.shape[:-1], plan.schedule.rows)
    layout = dataclasses.replace(layout, chunk_rows=int(attrs["chunk_rows"]))
    check_memory(s, states, layout, plan)
    if tuple(root["y"].shape[:-2 if layout.batch else -2]) != layout.batch or root["y"].shape[-2] < committed:
        raise StoreError(f"{source}: the store {path} does not match the checkpointed run")
    if root["y"].shape[-2] != plan.schedule.rows:
        # An interrupted run's store was cut to its rows; grow it back.
        for name in ("y", "t"):
            arr = root[name]
            shape = list(arr.shape)
            axis = len(layout.batch) if name == "y" or layout.time_transformed else 0
            shape[axis] = plan.schedule.rows
            arr.resize(tuple(shape))
    sim = _rebuild(source, meta, arrays)
    checkpoint = StoreCheckpoint(plan, lock)
    checkpoint.store = {"path": record["path"], "run_id": record["run_id"]}
    checkpoint.due = checkpoint.next_step(sim.steps_done)
    root.attrs.update({"complete": False, "interrupted": False})
    writer = Writer(root, layout)
    if s.events:
        # Events appended after the checkpoint are found again by the resumed run.
        writer.truncate_events(int(record.get("events_committed", 0)))
    return run(sim, plan, path, writer, committed, checkpoint)


# --- reading -------------------------------------------------------------------------------


def read(path: str | os.PathLike[str], *, allow_interrupted: bool = True) -> tuple["Trajectory", dict[str, Any]]:
    """The Trajectory of a store (its `y`, and `t` for a time-transformed method, are
    the store's arrays, read from disk as they are sliced) and the store's attributes."""
    from .events import Event, gather
    from .simulation import Trajectory

    source = _path(path, "path")
    if not source.exists():
        raise StoreError(f"{source}: no such store")
    attrs = _attrs_of(source)
    if attrs is None:
        raise StoreError(f"{source}: not a keplerfast store (a Zarr group written by integrate(..., out=...))")
    if attrs.get("format_version") != VERSION:
        raise StoreError(f"{source}: store format version {attrs.get('format_version')!r}; this keplerfast reads {VERSION}")
    if not attrs.get("complete") and not (allow_interrupted and attrs.get("interrupted")):
        raise StoreError(f"{source}: the run writing this store has not finished (row {attrs.get('rows_committed')} "
                         "committed); kf.resume(its checkpoint) finishes it")
    root = _zarr().open_group(store=str(source), mode="r")
    try:
        system = _catalog.from_record(attrs["system"])
        names = np.array(attrs["status_names"])
        batch = tuple(attrs["batch_shape"])
        status = names[np.asarray(root["status"][...])]
        stop_step = np.asarray(root["stop_step"][...])
        monitored = [np.asarray(root[name][...]) if name in root else None
                     for name in ("max_energy_error", "max_angular_momentum_error")]
        t = root["t"]
        time_transformed = t.ndim > 1 or (not batch and method_time_transformed(system, attrs["method"]))
        kinds = tuple(Event.from_record(e) for e in attrs.get("events", []))
        found = gather([_read_events(root, system.dim)] if kinds else [], kinds, batch, system.dim, system)
    except (KeyError, IndexError, TypeError, ValueError) as exc:
        raise StoreError(f"{source}: a keplerfast store with inconsistent contents ({exc})") from None

    def scalar(a: np.ndarray | None, kind: type) -> Any:
        return None if a is None else (kind(a) if a.ndim == 0 else a)

    traj = Trajectory(
        system=system,
        method=attrs["method"],
        dt=float(attrs["dt"]),
        t=t if time_transformed else np.asarray(t[...]),
        y=root["y"],
        final=np.asarray(root["final"][...]),
        status=scalar(status, str),
        steps=int(attrs["steps_done"]),
        stop_step=scalar(stop_step, int),
        max_energy_error=scalar(monitored[0], float),
        max_angular_momentum_error=scalar(monitored[1], float),
        interrupted=bool(attrs.get("interrupted")),
        events=found,
    )
    return traj, attrs


def method_time_transformed(system: Any, method: str) -> bool:
    return method in system.time_transformed_methods


def open(path: str | os.PathLike[str]) -> "Trajectory":  # noqa: A001 (kf.open, as the public interface names it)
    """The Trajectory of the store at `path` (written by `integrate(..., out=path)`)."""
    return read(path)[0]
