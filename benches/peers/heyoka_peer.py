"""heyoka peer: adaptive Taylor integration in batch (SIMD) mode.

One `taylor_adaptive_batch` integrator of batch size B (default: heyoka's
`recommended_simd_size()`, 4 with AVX2, 8 with AVX-512) is JIT-compiled once per
(tolerance, B, options) and cached. The n orbits are integrated B at a time: for
each chunk the state and time are reset (untimed) and `propagate_until(t_end)` is
called inside the timer - that call alone; the chunk times are summed
(timing.Stopwatch). A last partial chunk is padded with copies of its last orbit.

    batch(y0, steps, dt, *, tol=None, batch_size=None, high_accuracy=False,
          compact_mode=False, gm=1.0, repeats=3, warmup=1) -> PeerResult
        integrates over t in [0, steps*dt]; tol=None is heyoka's default (machine
        epsilon). The JIT build time and the real adaptive step counts are in info.
"""

from __future__ import annotations

import threading
import time

import numpy as np

from .common import PeerResult, missing_reason, as_states, check_steps_dt, energy_error
from .timing import Stopwatch, measure

try:  # importable without heyoka
    import heyoka as hy
    _IMPORT_EXC: BaseException | None = None
except Exception as exc:  # pragma: no cover - depends on the environment
    hy = None
    _IMPORT_EXC = exc

__all__ = ["available", "batch", "integrator", "recommended_batch_size"]

_lock = threading.Lock()
_cache: dict[tuple, tuple[object, float]] = {}


def available() -> str | None:
    return missing_reason("heyoka", _IMPORT_EXC)


def _require() -> None:
    if _IMPORT_EXC is not None:
        raise RuntimeError(available())


def recommended_batch_size() -> int:
    _require()
    return int(hy.recommended_simd_size())


def _kepler_sys(gm: float):
    x, y, z, vx, vy, vz = hy.make_vars("x", "y", "z", "vx", "vy", "vz")
    s = gm * (x * x + y * y + z * z) ** -1.5
    return [(x, vx), (y, vy), (z, vz), (vx, -s * x), (vy, -s * y), (vz, -s * z)]


def integrator(batch_size: int | None = None, tol: float | None = None, *,
               high_accuracy: bool = False, compact_mode: bool = False, gm: float = 1.0):
    """The cached (integrator, jit_seconds) for these options."""
    _require()
    b = int(batch_size or recommended_batch_size())
    key = (b, tol, bool(high_accuracy), bool(compact_mode), float(gm))
    with _lock:
        if key not in _cache:
            state = np.zeros((6, b))
            state[0] = 1.0
            state[4] = 1.0
            kw = {"high_accuracy": bool(high_accuracy), "compact_mode": bool(compact_mode)}
            if tol is not None:
                kw["tol"] = float(tol)
            t0 = time.perf_counter()
            ta = hy.taylor_adaptive_batch(_kepler_sys(float(gm)), state, **kw)
            _cache[key] = (ta, time.perf_counter() - t0)
        return _cache[key]


def batch(y0, steps: int, dt: float, *, tol: float | None = None, batch_size: int | None = None,
          high_accuracy: bool = False, compact_mode: bool = False, gm: float = 1.0,
          repeats: int = 3, warmup: int = 1) -> PeerResult:
    """heyoka batch-mode Taylor integration of the Kepler problem to t = steps*dt."""
    _require()
    y = as_states(y0)
    steps, dt = check_steps_dt(steps, dt)
    n = y.shape[0]
    ta, jit_seconds = integrator(batch_size, tol, high_accuracy=high_accuracy,
                                 compact_mode=compact_mode, gm=gm)
    b = int(ta.batch_size)
    t_end = steps * dt
    nchunks = -(-n // b)
    padded = np.empty((nchunks * b, 6))
    padded[:n] = y
    if nchunks * b > n:
        padded[n:] = y[-1]
    chunks = padded.reshape(nchunks, b, 6).transpose(0, 2, 1).copy()  # (chunk, 6, b)

    def run():
        out = np.empty_like(chunks)
        nsteps = np.zeros((nchunks, b), dtype=np.int64)
        sw = Stopwatch()
        for c in range(nchunks):
            ta.set_time(0.0)
            ta.state[:] = chunks[c]
            if t_end != 0.0:
                with sw:
                    ta.propagate_until(t_end)
                for j, res in enumerate(ta.propagate_res):
                    outcome = res[0]
                    if outcome != hy.taylor_outcome.time_limit:
                        raise RuntimeError(f"heyoka: orbit {c * b + j} stopped with {outcome}")
                    nsteps[c, j] = res[3]
            out[c] = ta.state
        return sw.total, sw.cpu_total, (out, nsteps)

    timing, (out, nsteps) = measure(run, repeats=repeats, warmup=warmup, self_timed=True)
    final = np.ascontiguousarray(out.transpose(0, 2, 1).reshape(-1, 6)[:n])
    ns = nsteps.reshape(-1)[:n]
    return PeerResult(
        name=f"heyoka-batch{b}" + (f"-tol{tol:g}" if tol is not None else ""), final=final,
        timing=timing, n=n, steps=steps, dt=dt, energy_error=energy_error(y, final, gm),
        info={"method": "taylor", "order": int(ta.order), "tol": float(ta.tol), "batch_size": b,
              "heyoka": getattr(hy, "__version__", "?"), "jit_seconds": jit_seconds,
              "t_end": t_end, "taylor_steps_median": float(np.median(ns)) if n else 0.0,
              "taylor_steps_max": int(ns.max()) if n else 0,
              "high_accuracy": bool(high_accuracy), "compact_mode": bool(compact_mode)})
