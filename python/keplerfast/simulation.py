"""`Simulation` (one engine, stepped) and `integrate` (a Simulation driven to the end,
saving as it goes). Both run the Rust engine; nothing here loops over orbits or steps."""

from __future__ import annotations

import os
import threading
import time
import warnings
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _core, _plan
from . import _validation as check
from ._plan import RunPlan, SaveSchedule, Setup, TimeSchedule
from .events import Event, Events, gather
from .checkpoint import RunCheckpoint, load_simulation, save_simulation
from .systems import System

FloatArray = NDArray[np.float64]

#: `integrate` and `Simulation.step` run the engine in calls of about _CALL_SECONDS each
#: (and at least _MIN_CHUNK_WORK orbit-steps), so that a progress bar and Ctrl-C get a
#: look-in while the per-call overhead stays far under 1%. Where the calls fall never
#: changes a result.
_MIN_CHUNK_WORK = 1 << 22
_CALL_SECONDS = 0.25

#: The status codes `_run` reads (indices into `_core.STATUS_NAMES`).
_OK_CODE = _core.STATUS_NAMES.index("ok")
_EVENT_CODE = _core.STATUS_NAMES.index("event")


class Simulation:
    """A batch of states `(..., dim)` under integration by one method at a fixed step.

    `step(n)` advances every state by n steps; `t`, `state` and `steps_done` read it.
    Each state's trajectory is bit-identical to integrating it alone, whatever the batch
    or thread count.
    """

    def __init__(
        self,
        system: System,
        y0: ArrayLike,
        dt: float,
        method: str = "yoshida4",
        *,
        compensated: bool = True,
        monitor: bool = False,
        events: Sequence[Event] | None = None,
    ) -> None:
        s = _plan.setup(system, method, dt, compensated, monitor, events)
        raw = check.state_array("y0", y0, s.system.dim)
        _plan.Footprint(_plan.engine_footprint(s, raw)).check(
            _plan.default_memory_limit(), _plan.DEFAULT_LIMIT, "step fewer orbits per Simulation"
        )
        self._start(s, raw)

    def _start(self, s: Setup, raw: np.ndarray) -> None:
        """Builds the engine for the states `raw` (`check.state_array`'s result, whose
        memory the caller has counted)."""
        y = check.finite_states("y0", raw)
        self._setup = s
        self.system = s.system
        self.method = s.method
        self.dt = s.dt
        self.compensated = s.compensated
        self.monitor = s.monitor
        self.time_transformed = s.time_transformed
        self.batch_shape: tuple[int, ...] = y.shape[:-1]
        flat = y.reshape(-1, s.system.dim)
        if self.time_transformed:
            flat = np.concatenate([flat, np.zeros((flat.shape[0], 1))], axis=1)
        self._engine = s.build(flat)
        # Held by `step` across its calls into the core, so that two threads cannot
        # interleave one Simulation's chunks.
        self._stepping = threading.Lock()
        # The events the engine met, as taken after each call (see `events`).
        self._found: list[Any] = []

    @property
    def n(self) -> int:
        """The number of states in the batch."""
        return int(self._engine.len)

    @property
    def steps_done(self) -> int:
        return int(self._engine.steps_done)

    @property
    def _engine_dim(self) -> int:
        """Values per state in the engine: the system's dim, plus t when time-transformed."""
        return int(self._engine.dim)

    @property
    def t(self) -> float | FloatArray:
        """The time reached, steps_done × dt (exact product, no accumulated sum); for a
        time-transformed method, each orbit's physical time, of the batch shape (a float
        for a lone state)."""
        if not self.time_transformed:
            return self.steps_done * self.dt
        t = self._engine.states()[:, -1]
        return float(t[0]) if self.batch_shape == () else t.reshape(self.batch_shape)

    @property
    def state(self) -> FloatArray:
        """The current states, shape `(..., dim)` (a stopped orbit: its last regular state)."""
        states = self._engine.states()[:, : self.system.dim]
        return np.ascontiguousarray(states).reshape(self.batch_shape + (self.system.dim,))

    def _statuses(self) -> tuple[Any, Any]:
        """(status, stop_step) from one call into the engine, shaped as the batch."""
        return self._shaped_statuses(*self._engine.statuses())

    def _shaped_statuses(self, codes: NDArray[np.uint8], stops: NDArray[np.uint64]) -> tuple[Any, Any]:
        """(status, stop_step) of the engine's status codes and stop steps, shaped as the batch."""
        names = self._engine.status_names(codes)
        steps = stops.astype(np.int64)
        if self.batch_shape == ():
            return str(names[0]), int(steps[0])
        return names.reshape(self.batch_shape), steps.reshape(self.batch_shape)

    @property
    def status(self) -> str | NDArray[np.str_]:
        """"ok" or why each orbit stopped ("collision", "non-finite")."""
        return self._statuses()[0]

    @property
    def stop_step(self) -> int | NDArray[np.int64]:
        """The steps each orbit completed before it stopped (steps_done while "ok")."""
        return self._statuses()[1]

    def monitored(self) -> tuple[FloatArray, FloatArray] | None:
        """Each orbit's running maxima of |relative energy error| and of the relative
        angular-momentum error at every step so far, or None unless `monitor=True`."""
        m = self._engine.monitor()
        if m is None:
            return None
        e, h = m
        return e.reshape(self.batch_shape), h.reshape(self.batch_shape)

    def step(self, n: int = 1, *, threads: int | None = None) -> "Simulation":
        """Advance every state by n steps, in calls into the core short enough that
        Ctrl-C answers within a fraction of a second: KeyboardInterrupt then leaves the
        Simulation at the end of its last call (`steps_done` says where), and stepping on
        gives bit for bit what one uninterrupted call would have."""
        steps = check.count("n", n)
        threads = _plan.thread_count(threads)
        # Taken before the engine is touched: reading it while another thread's call
        # runs would fail with PyO3's bare borrow error.
        if not self._stepping.acquire(blocking=False):
            raise _busy()
        try:
            done = self.steps_done
            if steps > check.MAX_COUNT - done:
                raise ValueError(f"n: {done} steps done and {steps} more exceed the core's step counter ({check.MAX_COUNT})")
            _drive(self, SaveSchedule(done + steps, None), np.empty((self.n, 0, self._engine_dim)), threads)
        finally:
            self._stepping.release()
        return self

    def _advance(self, call: _plan.EngineCall, out: FloatArray, threads: int | None) -> None:
        try:
            self._engine.advance(call.steps, call.save_every, out, call.row, threads)
        except RuntimeError as exc:  # PyO3's "Already mutably borrowed"
            if "borrow" not in str(exc):
                raise
            raise _busy() from exc

    def _take_events(self) -> None:
        """Moves the events the engine met since the last take into `_found`. The engine
        keeps them across its calls until then, so that a run's events come out in one
        take, already by orbit: nothing to merge or sort."""
        if self._setup.events:
            part = self._engine.take_events()
            if len(part[2]):
                self._found.append(part)

    def _events(self) -> Events:
        """`events`, for a caller that holds the engine (or knows nobody steps it)."""
        self._take_events()
        return gather(self._found, self._setup.events, self.batch_shape, self.system.dim, self.system)

    @property
    def events(self) -> Events:
        """The events met so far (of the `events=` given), a `kf.Events`."""
        # While another thread steps the engine, those met up to its last take.
        if not self._stepping.acquire(blocking=False):
            return gather(self._found, self._setup.events, self.batch_shape, self.system.dim, self.system)
        try:
            return self._events()
        finally:
            self._stepping.release()

    def save(self, path: str | os.PathLike[str]) -> None:
        """Writes a checkpoint to `path` atomically (see `keplerfast.checkpoint`)."""
        save_simulation(self, path)

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> "Simulation":
        """The Simulation checkpointed at `path`; stepping it on gives bit for bit what
        the saved one would have. Raises CheckpointError (a ValueError) for a truncated,
        corrupted, foreign or other-version file."""
        return load_simulation(path)

    def __repr__(self) -> str:
        return (
            f"Simulation({self.system!r}, n={self.n}, dt={self.dt!r}, method={self.method!r}, "
            f"steps_done={self.steps_done})"
        )


def _busy() -> RuntimeError:
    return RuntimeError(
        "Simulation.step: this Simulation is being stepped or read by another thread; "
        "step one Simulation from one thread at a time"
    )


@dataclass(frozen=True)
class Trajectory:
    """Saved states of an integration. `y` is `(..., n_saved, dim)`, `t` `(n_saved,)`
    (for a time-transformed method `(..., n_saved)`: each orbit's physical time), `final`
    `(..., dim)`, `status` a str (lone state) or an array of the batch shape."""

    system: System
    method: str
    dt: float
    t: FloatArray
    y: FloatArray
    final: FloatArray
    status: Any
    steps: int
    stop_step: Any = None
    max_energy_error: Any = None
    max_angular_momentum_error: Any = None
    interrupted: bool = False
    extra: dict[str, Any] = field(default_factory=dict)
    #: The events met (a `kf.Events`; empty when no `events=` were given).
    events: Any = None

    def __repr__(self) -> str:
        """A few lines: system, method, shapes, status counts, maximum errors (monitored
        over every step, else over the saved states of a small in-memory run)."""
        statuses, counts = np.unique(np.atleast_1d(np.asarray(self.status)), return_counts=True)
        lines = [
            f"Trajectory: {self.system!r}, method {self.method!r}, {self.steps:,} steps of dt = {self.dt:g}"
            + (" (interrupted)" if self.interrupted else ""),
            f"  t {np.shape(self.t)}, y {np.shape(self.y)}, final {np.shape(self.final)}",
            "  status: " + ", ".join(f"{n:,} {s}" for s, n in zip(statuses, counts)),
        ]
        if self.max_energy_error is not None:
            lines.append(
                f"  max over every step: |dE/E0| {np.nanmax(self.max_energy_error):.3g}, "
                f"|dh|/|h0| {np.nanmax(self.max_angular_momentum_error):.3g}"
            )
        elif isinstance(self.y, np.ndarray) and 0 < self.y.size <= 1_000_000:
            lines.append(f"  max at the saved states: |dE/E0| {np.nanmax(np.abs(self.energy_error()), initial=0.0):.3g}")
        return "\n".join(lines)

    def energy_error(self) -> FloatArray:
        """(E − E0)/|E0| per saved state, signed; E − E0 where E0 = 0."""
        e = self.system.energy(self.y)
        e0 = e[..., :1]
        scale = np.where(e0 == 0.0, 1.0, np.abs(e0))
        return (e - e0) / scale

    def angular_momentum_error(self) -> FloatArray:
        """|h − h0| / |h0| per saved state (vector norm); |h − h0| where h0 = 0."""
        h = self.system.conserved_momentum(self.y)
        if h is None:
            raise ValueError(f"{self.system.name} has no conserved angular momentum")
        h0 = h[..., :1, :]
        n0 = np.linalg.norm(h0, axis=-1)
        return np.linalg.norm(h - h0, axis=-1) / np.where(n0 == 0.0, 1.0, n0)


def integrate(
    system: System,
    y0: ArrayLike,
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
    checkpoint: str | os.PathLike[str] | None = None,
    checkpoint_every: int | None = None,
    out: str | os.PathLike[str] | None = None,
    t_eval: ArrayLike | None = None,
    events: Sequence[Event] | None = None,
) -> Trajectory:
    """Integrate `y0` `(dim,)` or `(..., dim)` for `steps` steps of `dt`.

    Keeps the states after steps 0, k, 2k, … and the final one for `save_every=k`; the
    initial and final states for None. A batch runs in parallel with the GIL released.

    `max_output_bytes` limits the memory the call holds, all of it counted before any
    work: the input's converted copy, the engine's state, the saved states and the
    working copies (default: half the physical memory).

    `checkpoint=path, checkpoint_every=k` writes a checkpoint (see `keplerfast.checkpoint`)
    at the start, every k steps and on Ctrl-C; `kf.resume(path)` finishes the run after a
    crash. Each checkpoint holds the states saved so far.

    `t_eval` (times, monotonic, within the run) keeps the states at exactly those times
    instead, each reached from the step before it by a sub-step of the method on a copy,
    so the run itself is untouched. `events` (a sequence of `kf.Event`) are located on
    the method's own trajectory (see `keplerfast.events`) and returned as `traj.events`.

    `out="run.zarr"` writes the saved states into a Zarr store as the run goes (see
    `keplerfast.store`): memory holds one window of rows, whatever the output's size,
    and checkpoints hold the engine state and the rows committed, not the states.
    """
    s = _plan.setup(system, method, dt, compensated, monitor, events)
    plan = RunPlan.make(
        steps,
        save_every,
        threads=threads,
        progress=progress,
        max_output_bytes=max_output_bytes,
        checkpoint=checkpoint,
        checkpoint_every=checkpoint_every,
        t_eval=t_eval,
        dt=s.dt,
    )
    if isinstance(plan.schedule, TimeSchedule) and s.time_transformed:
        raise ValueError(
            f"t_eval: {s.method} steps in a fictitious time, so each orbit's physical time at a step "
            "is known only as it runs; use a fixed-step method (events work with it, in physical time)"
        )
    raw = check.state_array("y0", y0, s.system.dim)
    if out is not None:
        from . import store

        return store.integrate(s, plan, raw, out)
    plan.check_memory(s, raw)
    sim = Simulation.__new__(Simulation)
    sim._start(s, raw)
    del raw
    writer = None if plan.checkpoint is None else RunCheckpoint(plan)
    try:
        out = np.empty((sim.n, plan.schedule.rows, s.engine_dim))
        if isinstance(plan.schedule, SaveSchedule):
            sim._engine.write_states(out, 0)
        if writer is not None:
            # At once, so a bad path fails before any work and an early crash is resumable.
            writer.write(sim, out)
        return _run(sim, plan, out, writer)
    finally:
        if writer is not None:
            writer.close()


def _run(sim: Simulation, plan: RunPlan, out: FloatArray, checkpoint: RunCheckpoint | None = None) -> Trajectory:
    """Drives `sim` (fresh, or resumed from a checkpoint) to `plan.steps`, filling `out`,
    and returns the Trajectory."""
    interrupted = False
    timed = isinstance(plan.schedule, TimeSchedule)
    # The states this drive starts from: the energy check at the end compares with them.
    start = out[:, 0] if not timed and sim.steps_done == 0 else sim._engine.states()
    if timed:
        sim._engine.set_output_times(plan.schedule.times)
    bar = _progress_bar(plan.steps, sim.steps_done) if plan.progress else None
    try:
        _drive(sim, plan.schedule, out, plan.threads, bar, checkpoint)
    except KeyboardInterrupt:
        # The states saved so far are kept (and checkpointed when checkpointing).
        if checkpoint is not None:
            checkpoint.write(sim, out)
        interrupted = True
    finally:
        if bar is not None:
            bar(None)
    done = sim.steps_done
    dim = sim.system.dim
    codes, stops = sim._engine.statuses()
    status, stop_step = sim._shaped_statuses(codes, stops)
    stopped = stops < done
    found = sim.events
    if timed:
        current = sim._engine.states()
        final = np.ascontiguousarray(current[:, :dim])
        t = plan.schedule.times
        rows_of = out
        if interrupted:
            rows_of[:, plan.schedule.rows_filled(done) :] = np.nan
        _blank_after_stops(rows_of, t, sim, np.asarray(status).reshape(-1), np.asarray(stop_step).reshape(-1), found)
        rows = rows_of.reshape(sim.batch_shape + rows_of.shape[1:])
        times: FloatArray = t
    else:
        k = plan.schedule.every
        step_index = plan.schedule.step_numbers(done)
        out = out[:, : len(step_index)]
        if k is None or done % k:
            # The last row is the current state: written there by the engine, and the
            # final states copied from it before a stopped orbit's row is blanked.
            sim._engine.write_states(out, len(step_index) - 1)
            current = out[:, -1]
            final = current[:, :dim].copy()
        else:
            current = sim._engine.states()
            final = np.ascontiguousarray(current[:, :dim])
        if done > 0:
            # The last row came from `state`; an orbit that stopped has no state at that
            # time, except at a terminal event: its last row is the state there.
            at_event = codes == _EVENT_CODE
            out[stopped & ~at_event, -1] = np.nan
            out[at_event, -1] = current[at_event]
        rows = out.reshape(sim.batch_shape + out.shape[1:])
        times = rows[..., dim] if sim.time_transformed else np.multiply(step_index, sim.dt, dtype=np.float64)
    warn_energy_drift(sim.system, start[:, :dim], final, codes == _OK_CODE, sim.dt)
    monitored = sim.monitored()
    return Trajectory(
        system=sim.system,
        method=sim.method,
        dt=sim.dt,
        t=times,
        y=rows[..., :dim],
        final=final.reshape(sim.batch_shape + (dim,)),
        status=status,
        steps=done,
        stop_step=stop_step,
        max_energy_error=None if monitored is None else monitored[0],
        max_angular_momentum_error=None if monitored is None else monitored[1],
        interrupted=interrupted,
        events=found,
    )


class EnergyDriftWarning(RuntimeWarning):
    """Orbits ended "ok" with an energy far from their initial one: the steps were too
    coarse to resolve them (see `warn_energy_drift`)."""


#: An orbit whose energy changed over the run by more than this fraction of its initial
#: energy is reported: the steps did not resolve it, however regular its state looks.
DRIFT_FRACTION = 0.25
#: The energy's scale is |E0|, but at least this fraction of the energy budget (the sum
#: of the energy's terms' magnitudes): for an orbit of almost zero energy (near-parabolic)
#: a relative error says nothing.
DRIFT_BUDGET_FLOOR = 1e-3


def warn_energy_drift(system: System, start: FloatArray, end: FloatArray, ok: NDArray[np.bool_], dt: float) -> None:
    """RuntimeWarning when orbits that ended "ok" (`ok`, per orbit) changed their energy
    by more than `DRIFT_FRACTION` of its scale between `start` and `end` `(n, dim)`.

    The engine stops a single step that jumps; an energy that wanders over many steps
    too coarse for the orbit (a bound orbit that ends unbound) passes each step's check
    and would otherwise end silently with status "ok". Only systems with a singular
    centre (the Kepler problems) have the budget this needs; a pendulum's energy error
    is bounded by its swing. The core reads the states where they are (rows of a run's
    output), with no copy of the batch."""
    count, worst, relative = _core.energy_drift(
        system.name, system._params(), start, end, ok, DRIFT_FRACTION, DRIFT_BUDGET_FLOOR
    )
    if count == 0:
        return
    warnings.warn(
        f"{count} of {ok.size} orbits ended with an energy far from their initial one "
        f"(worst: orbit {worst}, |E - E0|/|E0| = {relative:.3g}): steps of dt = {dt:g} do not "
        "resolve their closest approaches, so their states are not the system's trajectories. "
        "Use a smaller dt, a higher-order method, 'logh' (steps that shrink near the centre) "
        "or the exact Kepler drift ('kepler', 'wh').",
        EnergyDriftWarning,
        stacklevel=_caller_level(),
    )


def _caller_level() -> int:
    """The `stacklevel` of the first frame outside this package: a warning points at
    the user's line, however deep in keplerfast it is raised."""
    import sys

    package = os.path.dirname(__file__)
    frame, level = sys._getframe(1), 1
    while frame is not None and os.path.dirname(frame.f_code.co_filename) == package:
        frame, level = frame.f_back, level + 1
    return level


def _blank_after_stops(
    rows: FloatArray, t: FloatArray, sim: Simulation, status: Any, stop_step: Any, found: Events
) -> None:
    """NaN for the chosen times after an orbit stopped: after its terminal event, or
    after the last step it completed before a fault."""
    stopped = np.flatnonzero(status != "ok")
    if stopped.size == 0:
        return
    end = stop_step[stopped] * sim.dt
    # An orbit stopped by a terminal event: that event is its last.
    at_event = status[stopped] == "event"
    last = np.searchsorted(found.orbit, stopped[at_event], side="right") - 1
    end[at_event] = found.t[last]
    direction = 1.0 if sim.dt > 0 else -1.0
    after = direction * (t[None, :] - end[:, None]) > 0
    blanked = rows[stopped]
    blanked[after] = np.nan
    rows[stopped] = blanked


def _drive(
    sim: Simulation,
    schedule: SaveSchedule,
    out: FloatArray,
    threads: int | None,
    bar: Callable[[int | None], None] | None = None,
    checkpoint: RunCheckpoint | None = None,
) -> None:
    """Runs the engine from its step count to `schedule.steps`, saving into `out` as the
    schedule says, in calls of about _CALL_SECONDS (so Ctrl-C and the bar answer promptly
    however long the run), never below the work that keeps calls cheap, and ending at
    each checkpoint. KeyboardInterrupt passes through between two calls."""
    unit = schedule.every or 1
    least = max(unit, _MIN_CHUNK_WORK // sim.n + 1)
    chunk = least
    while sim.steps_done < schedule.steps:
        done = sim.steps_done
        end = done + chunk
        if end + chunk // 2 >= schedule.steps:
            # A remainder under half a call rides with this one: a call fewer (each
            # wakes the threads and waits for the last of them), none over 1.5 calls long.
            end = schedule.steps
        if checkpoint is not None:
            end = min(end, checkpoint.next_step(done))
        started = time.perf_counter()
        for call in schedule.calls(done, end):
            sim._advance(call, out, threads)
        elapsed = time.perf_counter() - started
        if elapsed > 0:
            chunk = int(min(max(least, (end - done) * _CALL_SECONDS / elapsed), 2 * chunk + least))
            chunk = max(unit, chunk - chunk % unit)
        if bar is not None:
            bar(end - done)
        if checkpoint is not None and end == checkpoint.next_step(done):
            checkpoint.write(sim, out)


def _progress_bar(total: int, initial: int = 0) -> Callable[[int | None], None]:
    try:
        from tqdm.auto import tqdm
    except ImportError:
        raise ImportError('progress=True needs tqdm: pip install "keplerfast[progress]" (in a source checkout: pip install ".[progress]")') from None
    bar = tqdm(total=total, initial=initial, unit="step", unit_scale=True, smoothing=0.1)

    def update(n: int | None) -> None:
        if n is None:
            bar.close()
        else:
            bar.update(n)

    return update
