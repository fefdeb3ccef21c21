"""`Simulation` (one engine, stepped) and `integrate` (a Simulation driven to the end,
saving as it goes). Both run the Rust engine; nothing here loops over orbits or steps."""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _core
from . import _validation as check
from .checkpoint import RunCheckpoint, load_simulation, save_simulation
from .systems import System

FloatArray = NDArray[np.float64]

#: `integrate` runs the engine in calls of about _CALL_SECONDS each (and at least
#: _MIN_CHUNK_WORK orbit-steps), so that a progress bar and Ctrl-C get a look-in while
#: the per-call overhead stays far under 1%. Where the calls fall never changes a result.
_MIN_CHUNK_WORK = 1 << 22
_CALL_SECONDS = 0.25

#: Time-transformed methods: `dt` is a step in a fictitious time, and the physical time
#: t is one more coordinate of the engine's state, after the system's own. `Simulation`
#: appends t = 0 to every initial state and splits t off again, so `Simulation.t` and
#: `Trajectory.t` have the batch shape (one time per orbit) for these methods.
TIME_TRANSFORMED_METHODS = frozenset({"logh", "logh4"})


def _method(system: System, method: Any) -> str:
    if not isinstance(method, str):
        raise TypeError(f"method: expected a method name (str), got {method!r}")
    valid = system.methods
    if method not in valid:
        raise ValueError(f"method: unknown method {method!r}; valid methods are {', '.join(valid)}")
    return method


def _system(system: Any) -> System:
    if not isinstance(system, System):
        raise TypeError(f"system: expected a keplerfast system (e.g. kf.Kepler()), got {system!r}")
    return system


def _threads(threads: Any) -> int | None:
    if threads is None:
        return None
    # Results never depend on the thread count, so an absurd one is capped (the core
    # caps it further), never an overflow or a million threads.
    return min(check.count("threads", threads, minimum=1), _MAX_THREADS)


_MAX_THREADS = 1 << 16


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
    ) -> None:
        self.system = _system(system)
        self.method = _method(self.system, method)
        self.dt = check.finite("dt", dt)
        if self.dt == 0.0:
            raise ValueError("dt: must be non-zero (negative integrates backwards), got 0.0")
        y = check.states("y0", y0, self.system.dim)
        self.batch_shape: tuple[int, ...] = y.shape[:-1]
        self.compensated = bool(compensated)
        self.monitor = bool(monitor)
        self.time_transformed = self.method in TIME_TRANSFORMED_METHODS
        flat = y.reshape(-1, self.system.dim)
        if self.time_transformed:
            flat = np.concatenate([flat, np.zeros((flat.shape[0], 1))], axis=1)
        self._engine = _core.Engine(
            self.system._core_system,
            self.system._params(),
            flat,
            self.dt,
            self.method,
            self.compensated,
            self.monitor,
        )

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
        codes, stops = self._engine.statuses()
        names = np.array(_core.STATUS_NAMES)[codes]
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
        """Advance every state by n steps."""
        steps = check.count("n", n)
        threads = _threads(threads)
        try:
            empty = np.empty((self.n, 0, self._engine_dim))
            self._engine.advance(steps, 0, empty, 0, threads)
        except RuntimeError as exc:  # PyO3's "Already mutably borrowed"
            raise RuntimeError(
                "Simulation.step: this Simulation is being stepped or read by another thread; "
                "step one Simulation from one thread at a time"
            ) from exc
        return self

    def _advance_saving(self, steps: int, save_every: int, out: FloatArray, row: int, threads: int | None) -> None:
        self._engine.advance(steps, save_every, out, row, threads)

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


def n_saved(steps: int, save_every: int | None) -> int:
    """How many states `integrate` keeps."""
    if save_every is None:
        return 2
    return steps // save_every + 1 + (1 if steps % save_every else 0)


def saved_steps(steps: int, save_every: int | None) -> np.ndarray:
    """The step numbers of the states `integrate` keeps (t = these × dt)."""
    if save_every is None:
        return np.array([0, steps])
    index = np.arange(steps // save_every + 1) * save_every
    return index if steps % save_every == 0 else np.append(index, steps)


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
) -> Trajectory:
    """Integrate `y0` `(dim,)` or `(..., dim)` for `steps` steps of `dt` (see API.md).

    Keeps the states after steps 0, k, 2k, … and the final one for `save_every=k`; the
    initial and final states for None. A batch runs in parallel with the GIL released.

    `checkpoint=path, checkpoint_every=k` writes a checkpoint (see `keplerfast.checkpoint`)
    at the start, every k steps and on Ctrl-C; `kf.resume(path)` finishes the run after a
    crash. Each checkpoint holds the states saved so far.
    """
    sim = Simulation(system, y0, dt, method, compensated=compensated, monitor=monitor)
    steps = check.count("steps", steps)
    k = None if save_every is None else check.count("save_every", save_every, minimum=1)
    threads = _threads(threads)
    rows = n_saved(steps, k)
    dim = sim._engine_dim
    need = sim.n * rows * dim * 8
    limit = check.physical_memory_bytes() // 2 if max_output_bytes is None else check.count("max_output_bytes", max_output_bytes)
    if need > limit:
        raise ValueError(
            f"the requested output needs {need:,} bytes ({sim.n} states x {rows} saved x {dim} values) "
            f"but the limit is {limit:,} bytes (max_output_bytes); save fewer states with a larger "
            f"save_every (or None), or integrate fewer orbits per call"
        )
    writer = _checkpoint_writer(checkpoint, checkpoint_every, steps, k, threads)
    out = np.empty((sim.n, rows, dim))
    out[:, 0] = sim._engine.states()
    if writer is not None:
        # At once, so a bad path fails before any work and an early crash is resumable.
        writer.write(sim, out)
    return _run(sim, steps, k, out, threads, progress, writer)


def _checkpoint_writer(
    checkpoint: Any, checkpoint_every: Any, steps: int, k: int | None, threads: int | None
) -> RunCheckpoint | None:
    if checkpoint is None:
        if checkpoint_every is not None:
            raise ValueError("checkpoint_every: given without checkpoint=path")
        return None
    if checkpoint_every is None:
        raise ValueError("checkpoint_every: required with checkpoint=path (an integer >= 1)")
    return RunCheckpoint(checkpoint, checkpoint_every, {"steps": steps, "save_every": k, "threads": threads})


def _run(
    sim: Simulation,
    steps: int,
    k: int | None,
    out: FloatArray,
    threads: int | None,
    progress: bool,
    checkpoint: RunCheckpoint | None = None,
) -> Trajectory:
    """Drives `sim` (fresh, or resumed from a checkpoint) to `steps`, filling `out`,
    and returns the Trajectory."""
    interrupted = _drive(sim, steps, k, out, threads, progress, checkpoint)
    done = sim.steps_done
    dim = sim.system.dim
    current = sim._engine.states()
    final = current[:, :dim].reshape(sim.batch_shape + (dim,))
    if k is None:
        out[:, 1] = current
    elif done % k:
        out[:, done // k + 1] = current
    step_index = saved_steps(done, k)
    out = out[:, : len(step_index)]
    status, stop_step = sim._statuses()
    if done > 0:
        # The last row came from `state`; an orbit that stopped has no state at that time.
        out[np.asarray(stop_step).reshape(-1) < done, -1] = np.nan
    monitored = sim.monitored()
    rows = out.reshape(sim.batch_shape + out.shape[1:])
    return Trajectory(
        system=sim.system,
        method=sim.method,
        dt=sim.dt,
        t=rows[..., dim] if sim.time_transformed else step_index * sim.dt,
        y=rows[..., :dim],
        final=final if dim == current.shape[1] else np.ascontiguousarray(final),
        status=status,
        steps=done,
        stop_step=stop_step,
        max_energy_error=None if monitored is None else monitored[0],
        max_angular_momentum_error=None if monitored is None else monitored[1],
        interrupted=interrupted,
    )


def _drive(
    sim: Simulation,
    steps: int,
    k: int | None,
    out: FloatArray,
    threads: int | None,
    progress: bool,
    checkpoint: RunCheckpoint | None = None,
) -> bool:
    """Run the engine from its step count to `steps`, in chunks when a progress bar,
    Ctrl-C or checkpoints need them; returns whether Ctrl-C cut the run short (the
    states saved so far are kept, and checkpointed when checkpointing)."""
    unit = 1 if k is None else k
    least = max(unit, _MIN_CHUNK_WORK // sim.n + 1)
    chunk = least
    bar = _progress_bar(steps, sim.steps_done) if progress else None
    try:
        while sim.steps_done < steps:
            done = sim.steps_done
            end = min(done + chunk, steps)
            if checkpoint is not None:
                end = min(end, done - done % checkpoint.every + checkpoint.every)
            started = time.perf_counter()
            _advance_to(sim, end, k, out, threads)
            elapsed = time.perf_counter() - started
            # Aim each call at _CALL_SECONDS, so Ctrl-C and the bar answer promptly
            # however long the run; never below the work that keeps calls cheap.
            if elapsed > 0:
                chunk = int(min(max(least, (end - done) * _CALL_SECONDS / elapsed), 2 * chunk + least))
                chunk = max(unit, chunk - chunk % unit)
            if bar is not None:
                bar(end - done)
            if checkpoint is not None and end % checkpoint.every == 0:
                checkpoint.write(sim, out)
    except KeyboardInterrupt:
        if checkpoint is not None:
            checkpoint.write(sim, out)
        return True
    finally:
        if bar is not None:
            bar(None)
    return False


def _advance_to(sim: Simulation, end: int, k: int | None, out: FloatArray, threads: int | None) -> None:
    """Advance to step `end`, saving the state after each multiple of k into row
    step // k. The engine counts save_every from the start of each call, so a call
    that starts between two saves (after a checkpoint or a resume) first runs alone
    up to the next one."""
    done = sim.steps_done
    if k is not None and done % k:
        head = min(k - done % k, end - done)
        reaches_save = (done + head) % k == 0
        sim._advance_saving(head, head if reaches_save else 0, out, (done + head) // k, threads)
        done += head
    if end > done:
        sim._advance_saving(end - done, 0 if k is None else k, out, 0 if k is None else done // k + 1, threads)


def _progress_bar(total: int, initial: int = 0) -> Callable[[int | None], None]:
    try:
        from tqdm.auto import tqdm
    except ImportError:
        raise ImportError("progress=True needs tqdm: pip install keplerfast[progress]") from None
    bar = tqdm(total=total, initial=initial, unit="step", unit_scale=True, smoothing=0.1)

    def update(n: int | None) -> None:
        if n is None:
            bar.close()
        else:
            bar.update(n)

    return update
