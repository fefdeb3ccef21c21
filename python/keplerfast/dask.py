"""Batches beyond one machine: `keplerfast.dask.integrate` runs the local `integrate`
on every chunk of a Dask array of states, on whatever `dask.distributed` client is
active (or Dask's local scheduler). Optional extra: `pip install "keplerfast[dask]"` (from a source checkout: `pip install ".[dask]"`).

Orbits never interact and each one's trajectory does not depend on the batch it rides
in, so the result is bit for bit the local `integrate` of the whole array.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from . import _core, _plan
from ._plan import RunPlan, TimeSchedule
from .events import Event, Events, gather
from .simulation import Trajectory
from .simulation import integrate as _local_integrate
from .systems import System

try:
    import dask
    import dask.array as da
except ImportError:
    raise ImportError('keplerfast.dask needs Dask: pip install "keplerfast[dask]" (in a source checkout: pip install ".[dask]")') from None

#: The dtype of a local run's status array: str, wide enough for every status name.
_STATUS_DTYPE = np.array(_core.STATUS_NAMES).dtype


@dataclass(frozen=True)
class DaskTrajectory:
    """`integrate`'s result as Dask arrays: `y` `(n, n_saved, dim)`, `final` `(n, dim)`,
    `status` `(n,)` (str), `stop_step` `(n,)`, and with `monitor=True` the per-orbit
    maxima; `t` `(n_saved,)` is numpy (for a time-transformed method each orbit's own
    physical times, `(n, n_saved)`, known only once computed: a Dask array).
    `compute()` gives the local Trajectory."""

    system: System
    method: str
    dt: float
    t: np.ndarray
    y: Any
    final: Any
    status: Any
    steps: int
    stop_step: Any
    max_energy_error: Any = None
    max_angular_momentum_error: Any = None
    #: The `events=` given, and per chunk its events as a delayed (orbit, event, t, y)
    #: with the chunk's local orbit indices, and the chunk's first global orbit index.
    event_kinds: tuple[Event, ...] = ()
    event_parts: tuple[Any, ...] = ()
    chunk_starts: tuple[int, ...] = ()

    def compute(self, **compute_kwargs: Any) -> Trajectory:
        """Runs the integration (each chunk once) and gathers it into a Trajectory, with
        the events of every chunk in one `kf.Events` (global orbit indices)."""
        monitored = self.max_energy_error is not None
        parts = [self.t, self.y, self.final, self.status, self.stop_step]
        if monitored:
            parts += [self.max_energy_error, self.max_angular_momentum_error]
        values = dask.compute(*parts, *self.event_parts, **compute_kwargs)
        t, y, final, status, stop_step = values[:5]
        found = values[len(parts):]
        return Trajectory(
            system=self.system,
            method=self.method,
            dt=self.dt,
            t=t,
            y=y,
            final=final,
            status=np.asarray(status, dtype=_STATUS_DTYPE),
            steps=self.steps,
            stop_step=stop_step,
            max_energy_error=values[5] if monitored else None,
            max_angular_momentum_error=values[6] if monitored else None,
            events=self._events(found, np.shape(final)[0]),
        )

    def _events(self, found: tuple[Any, ...], n: int) -> Events:
        shifted = [(orbit + start, event, t, y) for (orbit, event, t, y), start in zip(found, self.chunk_starts)]
        return gather(shifted, self.event_kinds, (n,), self.system.dim, self.system)


def _integrate_chunk(block: np.ndarray, system: System, dt: float, steps: int, options: dict[str, Any]) -> dict[str, Any]:
    """The local integrate of one chunk `(b, dim)`, as plain arrays."""
    # A chunk deserialised on a worker may sit unaligned in its message buffer, which
    # the engine cannot borrow: copy it then (the values, and so the result, are the same).
    block = np.require(block, dtype=np.float64, requirements=["C_CONTIGUOUS", "ALIGNED"])
    traj = _local_integrate(system, block, dt, steps, **options)
    result = {
        "y": traj.y,
        "final": traj.final,
        "status": np.asarray(traj.status),
        "stop_step": np.asarray(traj.stop_step, dtype=np.int64),
        "t": traj.t,
    }
    if traj.max_energy_error is not None:
        result["max_energy_error"] = traj.max_energy_error
        result["max_angular_momentum_error"] = traj.max_angular_momentum_error
    ev = traj.events
    result["events"] = (ev.orbit, ev.event, ev.t, ev.y)
    return result


def integrate(
    system: System,
    y0: Any,
    dt: float,
    steps: int,
    method: str = "yoshida4",
    save_every: int | None = None,
    progress: bool = False,
    *,
    monitor: bool = False,
    threads: int | None = None,
    compensated: bool = True,
    max_output_bytes: int | None = None,
    out: Any = None,
    t_eval: Any = None,
    events: Any = None,
) -> "DaskTrajectory | StoreRun":
    """`keplerfast.integrate` over a Dask array `y0` `(n, dim)` chunked along the
    orbits (the state axis is rechunked to one chunk). Nothing runs until the result's
    arrays are computed; `threads` and `max_output_bytes` apply to each chunk. Every
    option, and the memory the largest chunk will hold, is checked here, before the graph
    is built (and again by each chunk's `integrate`, on its worker); states are checked
    for finiteness by the chunk that holds them, when it runs. `t_eval` and `events` are
    those of the local `integrate`; the events of all chunks are gathered by `compute()`
    with global orbit indices.

    `out="run.zarr"`: every worker writes its orbits into one Zarr store (regions by
    orbit, each a whole number of the store's chunks) as its run goes; the result is a
    `StoreRun` whose `compute()` runs them and returns `kf.open(out)`, and
    `dask.array.from_zarr(out, component="y")` reads the states back. Each worker
    appends its events (global orbit indices) to arrays of its own in the store; the
    last task gathers them into `events/*`, so `kf.open(out).events` equals the local
    run's."""
    s = _plan.setup(system, method, dt, compensated, monitor, events)
    plan = RunPlan.make(
        steps, save_every, threads=threads, progress=progress, max_output_bytes=max_output_bytes, local=False,
        t_eval=t_eval, dt=s.dt,
    )
    timed = isinstance(plan.schedule, TimeSchedule)
    if timed and s.time_transformed:
        raise ValueError(f"t_eval: {s.method} steps in a fictitious time; use a fixed-step method")
    system, method, dt, dim = s.system, s.method, s.dt, s.system.dim

    states = y0 if isinstance(y0, da.Array) else da.asarray(y0)
    if states.ndim != 2 or states.shape[1] != dim:
        raise ValueError(f"y0: expected a Dask array of shape (n, {dim}), got shape {states.shape}")
    if states.dtype.kind not in "fiu":
        raise TypeError(f"y0: expected an array of real numbers, got dtype {states.dtype}")
    if any(np.isnan(c) for c in states.chunks[0]):
        raise ValueError("y0: the chunk sizes along the orbits are unknown; call y0.compute_chunk_sizes() first")
    if states.shape[0] == 0:
        raise ValueError(f"y0: the batch is empty (shape {states.shape})")
    # The largest chunk as its worker receives it: shape and dtype, no values (no memory).
    largest = np.lib.stride_tricks.as_strided(np.zeros(1, states.dtype), (max(states.chunks[0]), dim), (0, 0))
    plan.check_memory(s, largest)
    states = states.astype(np.float64).rechunk({1: -1})

    options = {
        "method": method,
        "save_every": plan.schedule.every,
        "monitor": s.monitor,
        "threads": plan.threads,
        "compensated": s.compensated,
        "max_output_bytes": plan.max_output_bytes,
        "t_eval": plan.schedule.times if timed else None,
        "events": s.events,
    }
    rows = plan.schedule.rows
    time_transformed = s.time_transformed
    columns: dict[str, list[Any]] = {"y": [], "final": [], "status": [], "stop_step": []}
    if time_transformed:
        columns["t"] = []
    if monitor:
        columns.update(max_energy_error=[], max_angular_momentum_error=[])
    if out is not None:
        return _into_store(s, plan, states, out)
    event_parts, starts = [], np.concatenate([[0], np.cumsum(states.chunks[0])[:-1]]).astype(int).tolist()
    for block, b in zip(states.to_delayed().ravel(), states.chunks[0]):
        part = dask.delayed(_integrate_chunk, pure=True)(block, system, dt, plan.steps, options)
        event_parts.append(part["events"])
        columns["y"].append(da.from_delayed(part["y"], shape=(b, rows, dim), dtype=np.float64))
        columns["final"].append(da.from_delayed(part["final"], shape=(b, dim), dtype=np.float64))
        columns["status"].append(da.from_delayed(part["status"], shape=(b,), dtype=_STATUS_DTYPE))
        columns["stop_step"].append(da.from_delayed(part["stop_step"], shape=(b,), dtype=np.int64))
        if time_transformed:
            columns["t"].append(da.from_delayed(part["t"], shape=(b, rows), dtype=np.float64))
        if monitor:
            for name in ("max_energy_error", "max_angular_momentum_error"):
                columns[name].append(da.from_delayed(part[name], shape=(b,), dtype=np.float64))
    joined = {name: da.concatenate(arrays, axis=0) for name, arrays in columns.items()}
    return DaskTrajectory(
        system=system,
        method=method,
        dt=dt,
        t=joined["t"] if time_transformed else (plan.schedule.times if timed else plan.schedule.step_numbers() * dt),
        y=joined["y"],
        final=joined["final"],
        status=joined["status"],
        steps=plan.steps,
        stop_step=joined["stop_step"],
        max_energy_error=joined.get("max_energy_error"),
        max_angular_momentum_error=joined.get("max_angular_momentum_error"),
        event_kinds=s.events,
        event_parts=tuple(event_parts),
        chunk_starts=tuple(starts),
    )


@dataclass(frozen=True)
class StoreRun:
    """A `keplerfast.dask.integrate(..., out=path)` graph: `compute()` runs every chunk
    (each writing its orbits into the store at `path`) and returns the store's
    Trajectory; `written` is the Dask delayed object that does so."""

    path: str
    written: Any

    def compute(self, **compute_kwargs: Any) -> Trajectory:
        from .store import open as open_store

        dask.compute(self.written, **compute_kwargs)
        return open_store(self.path)


def _into_store(s: "_plan.Setup", plan: RunPlan, states: Any, out: Any) -> StoreRun:
    from . import store

    chunks = tuple(int(c) for c in states.chunks[0])
    path = str(store.create_shared(s, plan, chunks, out))
    starts = np.cumsum((0,) + chunks[:-1])
    times = plan.schedule.times if isinstance(plan.schedule, TimeSchedule) else None
    local = RunPlan.make(plan.steps, plan.schedule.every, threads=plan.threads, t_eval=times, dt=s.dt)
    parts = [
        dask.delayed(store.write_region, pure=False)(block, s, local, path, int(first))
        for block, first in zip(states.to_delayed().ravel(), starts)
    ]
    return StoreRun(path, dask.delayed(store.complete_shared, pure=False)(path, plan.steps, parts))
