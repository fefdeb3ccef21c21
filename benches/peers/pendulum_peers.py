"""Peers for the pendulum work-precision workload: heyoka (batch Taylor) and scipy DOP853.

Units: l = g = m = 1, so the small-angle period is 2*pi. States as keplerfast's:
simple pendulum [theta, theta_dot], spherical pendulum [theta, phi, theta_dot, phi_dot]
(theta from the downward vertical). Energies E = 1/2 theta_dot^2 - cos(theta) and
E = 1/2 (theta_dot^2 + sin^2(theta) phi_dot^2) - cos(theta). The spherical equations in
these coordinates are singular only at the poles, which orbits with p_phi != 0 avoid.

    heyoka(kind, y0, t_end, *, tol, repeats, warmup) -> PeerResult
    dop853(kind, y0, t_end, *, rtol, atol, repeats, warmup) -> PeerResult
kind is "simple" or "spherical"; as in heyoka_peer, the integrator is JIT-compiled once
per (kind, tol) and only propagate_until is timed; DOP853 integrates all states stacked
into one ODE (one shared step), timing the solve_ivp call.
"""

from __future__ import annotations

import threading
import time

import numpy as np

from .common import PeerResult, missing_reason
from .timing import Stopwatch, measure

try:  # importable without heyoka
    import heyoka as hy
    _HY_EXC: BaseException | None = None
except Exception as exc:  # pragma: no cover - depends on the environment
    hy = None
    _HY_EXC = exc

try:
    import scipy
    from scipy.integrate import solve_ivp
    _SP_EXC: BaseException | None = None
except Exception as exc:  # pragma: no cover
    scipy = None
    solve_ivp = None
    _SP_EXC = exc

DIMS = {"simple": 2, "spherical": 4}

_lock = threading.Lock()
_cache: dict[tuple, tuple[object, float]] = {}


def heyoka_available() -> str | None:
    return missing_reason("heyoka", _HY_EXC)


def scipy_available() -> str | None:
    return missing_reason("scipy", _SP_EXC)


def energy(kind: str, y: np.ndarray) -> np.ndarray:
    if kind == "simple":
        return 0.5 * y[..., 1] ** 2 - np.cos(y[..., 0])
    st = np.sin(y[..., 0])
    return 0.5 * (y[..., 2] ** 2 + (st * y[..., 3]) ** 2) - np.cos(y[..., 0])


def _relative(e0: np.ndarray, e: np.ndarray) -> np.ndarray:
    return (e - e0) / np.where(e0 == 0.0, 1.0, np.abs(e0))


def _heyoka_sys(kind: str):
    if kind == "simple":
        th, om = hy.make_vars("th", "om")
        return [(th, om), (om, -hy.sin(th))]
    th, ph, thd, phd = hy.make_vars("th", "ph", "thd", "phd")
    s, c = hy.sin(th), hy.cos(th)
    return [(th, thd), (ph, phd), (thd, s * c * phd * phd - s), (phd, -2.0 * thd * phd * c / s)]


def _integrator(kind: str, tol: float):
    key = (kind, float(tol))
    with _lock:
        if key not in _cache:
            b = int(hy.recommended_simd_size())
            d = DIMS[kind]
            state = np.full((d, b), 0.5)
            t0 = time.perf_counter()
            ta = hy.taylor_adaptive_batch(_heyoka_sys(kind), state, tol=float(tol))
            _cache[key] = (ta, time.perf_counter() - t0)
        return _cache[key]


def heyoka(kind: str, y0: np.ndarray, t_end: float, *, tol: float, repeats: int = 3,
           warmup: int = 1) -> PeerResult:
    if _HY_EXC is not None:
        raise RuntimeError(heyoka_available())
    d = DIMS[kind]
    y = np.asarray(y0, dtype=float).reshape(-1, d)
    n = y.shape[0]
    ta, jit = _integrator(kind, tol)
    b = int(ta.batch_size)
    nchunks = -(-n // b)
    padded = np.empty((nchunks * b, d))
    padded[:n] = y
    padded[n:] = y[-1]
    chunks = padded.reshape(nchunks, b, d).transpose(0, 2, 1).copy()

    def run():
        out = np.empty_like(chunks)
        sw = Stopwatch()
        for c in range(nchunks):
            ta.set_time(0.0)
            ta.state[:] = chunks[c]
            with sw:
                ta.propagate_until(t_end)
            for j, res in enumerate(ta.propagate_res):
                if res[0] != hy.taylor_outcome.time_limit:
                    raise RuntimeError(f"heyoka: state {c * b + j} stopped with {res[0]}")
            out[c] = ta.state
        return sw.total, sw.cpu_total, out

    timing, out = measure(run, repeats=repeats, warmup=warmup, self_timed=True)
    final = np.ascontiguousarray(out.transpose(0, 2, 1).reshape(-1, d)[:n])
    return PeerResult(name=f"heyoka-{kind}-tol{tol:g}", final=final, timing=timing, n=n, steps=1,
                      dt=t_end, energy_error=_relative(energy(kind, y), energy(kind, final)),
                      info={"method": "taylor", "order": int(ta.order), "tol": float(tol),
                            "batch_size": b, "jit_seconds": jit})


def _rhs(kind: str, n: int):
    if kind == "simple":
        def f(t, u):
            return np.concatenate([u[n:], -np.sin(u[:n])])
        return f

    def g(t, u):
        th, thd, phd = u[:n], u[2 * n:3 * n], u[3 * n:]
        s, c = np.sin(th), np.cos(th)
        return np.concatenate([thd, phd, s * c * phd * phd - s, -2.0 * thd * phd * c / s])
    return g


def dop853(kind: str, y0: np.ndarray, t_end: float, *, rtol: float, atol: float, repeats: int = 1,
           warmup: int = 0) -> PeerResult:
    if _SP_EXC is not None:
        raise RuntimeError(scipy_available())
    d = DIMS[kind]
    y = np.asarray(y0, dtype=float).reshape(-1, d)
    n = y.shape[0]
    u0 = np.ascontiguousarray(y.T).reshape(-1)
    f = _rhs(kind, n)

    def run():
        return solve_ivp(f, (0.0, t_end), u0, method="DOP853", t_eval=[t_end], rtol=rtol, atol=atol)

    timing, sol = measure(run, repeats=repeats, warmup=warmup)
    if not sol.success:
        raise RuntimeError(f"DOP853 failed: {sol.message}")
    final = np.ascontiguousarray(sol.y[:, -1].reshape(d, n).T)
    return PeerResult(name=f"scipy-dop853-{kind}-rtol{rtol:g}", final=final, timing=timing, n=n,
                      steps=1, dt=t_end, energy_error=_relative(energy(kind, y), energy(kind, final)),
                      info={"method": "DOP853", "rtol": rtol, "atol": atol, "nfev": int(sol.nfev)})
