"""`Simulation` (one engine, stepped) and `integrate` (a Simulation driven to the end,
saving as it goes). Both run the Rust engine; nothing here loops over orbits or steps."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _core
from . import _validation as check
from .systems import System

FloatArray = NDArray[np.float64]

#: `integrate` runs the engine in about 100 calls, each of at least this many
#: orbit-steps, so that a progress bar and Ctrl-C get a look-in while the per-call
#: overhead stays far under 1%. Where the calls fall never changes a result.
_MIN_CHUNK_WORK = 1 << 22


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
    return None if threads is None else check.count("threads", threads, minimum=1)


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
        self._engine = _core.Engine(
            self.system._core_system,
            self.system._params(),
            y.reshape(-1, self.system.dim),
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
    def t(self) -> float:
        """The time reached, steps_done × dt (exact product, no accumulated sum)."""
        return self.steps_done * self.dt

    @property
    def state(self) -> FloatArray:
        """The current states, shape `(..., dim)` (a stopped orbit: its last regular state)."""
        return self._engine.states().reshape(self.batch_shape + (self.system.dim,))

    @property
    def status(self) -> str | NDArray[np.str_]:
        """"ok" or why each orbit stopped ("collision", "non-finite")."""
        s = np.array([("ok" if st is None else st[0]) for st in self._engine.statuses()])
        return str(s[0]) if self.batch_shape == () else s.reshape(self.batch_shape)

    @property
    def stop_step(self) -> int | NDArray[np.int64]:
        """The steps each orbit completed before it stopped (steps_done while "ok")."""
        s = np.array([(self.steps_done if st is None else st[1]) for st in self._engine.statuses()], dtype=np.int64)
        return int(s[0]) if self.batch_shape == () else s.reshape(self.batch_shape)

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
        empty = np.empty((self.n, 0, self.system.dim))
        self._engine.advance(steps, 0, empty, 0, _threads(threads))
        return self

    def _advance_saving(self, steps: int, save_every: int, out: FloatArray, row: int, threads: int | None) -> None:
        self._engine.advance(steps, save_every, out, row, threads)

    def __repr__(self) -> str:
        return (
            f"Simulation({self.system!r}, n={self.n}, dt={self.dt!r}, method={self.method!r}, "
            f"steps_done={self.steps_done})"
        )


@dataclass(frozen=True)
class Trajectory:
    """Saved states of an integration. `y` is `(..., n_saved, dim)`, `t` `(n_saved,)`,
    `final` `(..., dim)`, `status` a str (lone state) or an array of the batch shape."""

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
) -> Trajectory:
    """Integrate `y0` `(dim,)` or `(..., dim)` for `steps` steps of `dt` (see API.md).

    Keeps the states after steps 0, k, 2k, … and the final one for `save_every=k`; the
    initial and final states for None. A batch runs in parallel with the GIL released.
    """
    sim = Simulation(system, y0, dt, method, compensated=compensated, monitor=monitor)
    steps = check.count("steps", steps)
    k = None if save_every is None else check.count("save_every", save_every, minimum=1)
    threads = _threads(threads)
    rows = n_saved(steps, k)
    dim = sim.system.dim
    need = sim.n * rows * dim * 8
    limit = check.physical_memory_bytes() // 2 if max_output_bytes is None else check.count("max_output_bytes", max_output_bytes)
    if need > limit:
        raise ValueError(
            f"the requested output needs {need:,} bytes ({sim.n} states x {rows} saved x {dim} values) "
            f"but the limit is {limit:,} bytes (max_output_bytes); save fewer states with a larger "
            f"save_every (or None), or integrate fewer orbits per call"
        )
    out = np.empty((sim.n, rows, dim))
    out[:, 0] = sim.state.reshape(-1, dim)
    interrupted = _drive(sim, steps, k, out, threads, progress)
    done = sim.steps_done
    final = sim.state
    if k is None:
        out[:, 1] = final.reshape(-1, dim)
        step_index = np.array([0, done])
    else:
        saved = done // k
        step_index = np.arange(saved + 1) * k
        if done % k:
            out[:, saved + 1] = final.reshape(-1, dim)
            step_index = np.append(step_index, done)
        out = out[:, : len(step_index)]
    if done > 0:
        # The last row came from `state`; an orbit that stopped has no state at that time.
        out[np.atleast_1d(sim.stop_step) < done, -1] = np.nan
    monitored = sim.monitored()
    return Trajectory(
        system=sim.system,
        method=sim.method,
        dt=sim.dt,
        t=step_index * sim.dt,
        y=out.reshape(sim.batch_shape + out.shape[1:]),
        final=final,
        status=sim.status,
        steps=done,
        stop_step=sim.stop_step,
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
) -> bool:
    """Run the engine to `steps`, in chunks when a progress bar needs them; returns
    whether Ctrl-C cut the run short (the states saved so far are kept)."""
    unit = 1 if k is None else k
    chunk = max(steps // 100, _MIN_CHUNK_WORK // sim.n + 1)
    chunk = max(unit, chunk - chunk % unit)
    bar = _progress_bar(steps) if progress else None
    row = 1
    done = 0
    try:
        while done < steps:
            n = min(chunk, steps - done)
            sim._advance_saving(n, 0 if k is None else k, out, row, threads)
            if k is not None:
                row += n // k
            done += n
            if bar is not None:
                bar(n)
    except KeyboardInterrupt:
        return True
    finally:
        if bar is not None:
            bar(None)
    return False


def _progress_bar(total: int) -> Callable[[int | None], None]:
    try:
        from tqdm.auto import tqdm
    except ImportError:
        raise ImportError("progress=True needs tqdm: pip install keplerfast[progress]") from None
    bar = tqdm(total=total, unit="step", unit_scale=True, smoothing=0.1)

    def update(n: int | None) -> None:
        if n is None:
            bar.close()
        else:
            bar.update(n)

    return update
