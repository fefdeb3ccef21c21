"""A small timeit-style helper: medians of repeats, with untimed setup.

The machine the benchmarks run on is shared (2 cores, other jobs compiling), so a
single timing is noise. `measure` runs `setup()` (untimed) then `fn(*args)` (timed)
`warmup + repeats` times, with the garbage collector off during the timed call,
and reports the median of the `repeats` timed runs (plus min and all samples). Each
repeat also records the process's CPU time (all threads), which a loaded machine
disturbs far less than wall time: a run descheduled for half its wall time still
shows its own CPU seconds.

`Stopwatch` accumulates several timed sections inside one run, for peers where
only part of the work belongs inside the timer (e.g. heyoka's `propagate_until`
calls, but not the state resets between batches).
"""

from __future__ import annotations

import gc
import statistics
import time
from dataclasses import dataclass, field
from typing import Any, Callable


@dataclass
class Timing:
    samples: list[float] = field(default_factory=list)  # seconds, one per timed repeat
    cpu_samples: list[float] = field(default_factory=list)  # process CPU seconds, same repeats

    @property
    def cpu_median(self) -> float:
        return statistics.median(self.cpu_samples) if self.cpu_samples else float("nan")

    @property
    def median(self) -> float:
        return statistics.median(self.samples) if self.samples else float("nan")

    @property
    def min(self) -> float:
        return min(self.samples) if self.samples else float("nan")

    @property
    def max(self) -> float:
        return max(self.samples) if self.samples else float("nan")

    @property
    def spread(self) -> float:
        """(max - min) / median: a crude noise indicator."""
        if len(self.samples) < 2:
            return 0.0
        return (self.max - self.min) / self.median

    def __repr__(self) -> str:  # pragma: no cover - cosmetic
        return (f"Timing(median={self.median:.6g}s, min={self.min:.6g}s, "
                f"n={len(self.samples)}, spread={self.spread:.1%})")


class Stopwatch:
    """Accumulating timer: `with sw: ...` adds the block's wall time to `sw.total` and its
    process CPU time to `sw.cpu_total`."""

    __slots__ = ("total", "cpu_total", "_t0", "_c0")

    def __init__(self) -> None:
        self.total = 0.0
        self.cpu_total = 0.0
        self._t0 = 0.0
        self._c0 = 0.0

    def __enter__(self) -> "Stopwatch":
        self._c0 = time.process_time()
        self._t0 = time.perf_counter()
        return self

    def __exit__(self, *exc: Any) -> None:
        self.total += time.perf_counter() - self._t0
        self.cpu_total += time.process_time() - self._c0


def measure(fn: Callable[..., Any], *, setup: Callable[[], tuple] | None = None,
            repeats: int = 5, warmup: int = 1,
            self_timed: bool = False) -> tuple[Timing, Any]:
    """Time `fn(*setup())`; return (Timing, result of the last timed call).

    - `setup()` returns the argument tuple for `fn`; it runs before every call and is
      never timed (fresh simulations, fresh copies of the initial state, ...).
    - `self_timed=True`: `fn` returns `(seconds, result)` itself (a C kernel's own
      clock), or `(seconds, cpu_seconds, result)` (a Stopwatch's two totals), and that
      figure is recorded instead of the time around the call; with the two-tuple the
      CPU time is the one around the call.
    - `warmup` untimed calls run first (JIT, caches, thread pools, page faults).
    """
    repeats = max(1, int(repeats))
    timing = Timing()
    result: Any = None
    gc_was_enabled = gc.isenabled()
    try:
        for k in range(max(0, int(warmup)) + repeats):
            args = setup() if setup is not None else ()
            gc.disable()
            c0 = time.process_time()
            t0 = time.perf_counter()
            out = fn(*args)
            t1 = time.perf_counter()
            cpu = time.process_time() - c0
            if gc_was_enabled:
                gc.enable()
            seconds = t1 - t0
            if self_timed and len(out) == 3:
                seconds, cpu, out = out
            elif self_timed:
                seconds, out = out
            if k >= warmup:
                timing.samples.append(float(seconds))
                timing.cpu_samples.append(float(cpu))
                result = out
    finally:
        if gc_was_enabled:
            gc.enable()
    return timing, result
