"""scipy.integrate.solve_ivp(method="DOP853") over a few orbits, stacked into one ODE.

The n orbits are stacked into one state vector of length 6n (structure of arrays:
x[0..n), y[..], ..., vz[..]) and the right-hand side is vectorised with numpy, so
one DOP853 integration advances them all. The step size is therefore shared: the
error norm is over the whole stacked vector and the hardest orbit sets the step
for all (per-orbit adaptivity would mean n Python-level integrations). Only the
final state is kept (t_eval=[t_end]), so memory stays O(n). The timer covers the
solve_ivp call alone.

    dop853(y0, steps, dt, *, rtol=1e-10, atol=1e-12, gm=1.0, repeats=1, warmup=0)
        -> PeerResult   (integrates over t in [0, steps*dt]; dt only sets the span
                         and the ns/orbit-step normalisation; nfev and steps_approx = nfev/12 (accepted + rejected) in info)
"""

from __future__ import annotations

import numpy as np

from .common import PeerResult, missing_reason, as_states, check_steps_dt, energy_error
from .timing import measure

try:  # importable without scipy
    import scipy
    from scipy.integrate import solve_ivp
    _IMPORT_EXC: BaseException | None = None
except Exception as exc:  # pragma: no cover - depends on the environment
    scipy = None
    solve_ivp = None
    _IMPORT_EXC = exc

__all__ = ["available", "dop853"]


def available() -> str | None:
    return missing_reason("scipy", _IMPORT_EXC)


def _rhs(gm: float, n: int):
    def f(t, u):
        q = u[: 3 * n].reshape(3, n)
        r2 = q[0] * q[0] + q[1] * q[1] + q[2] * q[2]
        s = -gm / (r2 * np.sqrt(r2))
        du = np.empty_like(u)
        du[: 3 * n] = u[3 * n:]
        np.multiply(q, s, out=du[3 * n:].reshape(3, n))
        return du
    return f


def dop853(y0, steps: int, dt: float, *, rtol: float = 1e-10, atol: float = 1e-12,
           gm: float = 1.0, repeats: int = 1, warmup: int = 0) -> PeerResult:
    """DOP853 on the stacked system over [0, steps*dt] at the given rtol/atol."""
    if _IMPORT_EXC is not None:
        raise RuntimeError(available())
    y = as_states(y0)
    steps, dt = check_steps_dt(steps, dt)
    n = y.shape[0]
    t_end = steps * dt
    u0 = np.ascontiguousarray(y.T).reshape(-1)  # (6n,) SoA
    f = _rhs(float(gm), n)

    def run():
        if steps == 0:
            return None
        return solve_ivp(f, (0.0, t_end), u0, method="DOP853", t_eval=[t_end],
                         rtol=rtol, atol=atol)

    timing, sol = measure(run, repeats=repeats, warmup=warmup)
    if sol is None:
        final = y.copy()
        info = {"nfev": 0, "steps_approx": 0}
    else:
        if not sol.success:
            raise RuntimeError(f"DOP853 failed: {sol.message}")
        final = np.ascontiguousarray(sol.y[:, -1].reshape(6, n).T)
        info = {"nfev": int(sol.nfev), "steps_approx": int(round((sol.nfev - 2) / 12))}
    info.update({"method": "DOP853", "rtol": rtol, "atol": atol, "scipy": scipy.__version__,
                 "t_end": t_end, "stacked": True})
    return PeerResult(name=f"scipy-dop853-rtol{rtol:g}", final=final, timing=timing, n=n,
                      steps=steps, dt=dt, energy_error=energy_error(y, final, gm), info=info)
