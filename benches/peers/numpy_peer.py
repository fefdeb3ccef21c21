"""numpy-vectorised KDK leapfrog over (n, 6): what a physicist writes first.

Same scheme and the same floating-point operations, in the same order, as the C
reference (kick h/2, drift h, force, kick h/2; the force cached between steps;
r2 = x*x + y*y + z*z, s = gm / (r2 * sqrt(r2)), a = -s r), so its final states are
bit-identical to c_peer.leapfrog's (a useful cross-check). Internally structure
of arrays, (3, n) positions and velocities, with preallocated buffers and in-place
ufuncs (no temporaries in the step loop).

    leapfrog(y0, steps, dt, *, gm=1.0, repeats=3, warmup=1) -> PeerResult
"""

from __future__ import annotations

import numpy as np

from .common import PeerResult, as_states, check_steps_dt, energy_error
from .timing import measure

__all__ = ["available", "leapfrog"]


def available() -> str | None:
    return None  # numpy is a hard dependency of the harness itself


def _kdk(y: np.ndarray, steps: int, h: float, gm: float) -> np.ndarray:
    n = y.shape[0]
    q = np.ascontiguousarray(y[:, :3].T)  # (3, n)
    v = np.ascontiguousarray(y[:, 3:].T)
    a = np.empty_like(q)
    r2 = np.empty(n)
    tmp = np.empty(n)
    s = np.empty(n)
    kick = np.empty_like(q)
    hh = 0.5 * h

    def force() -> None:
        # r2 = x*x + y*y + z*z (left to right, as in C)
        np.multiply(q[0], q[0], out=r2)
        np.multiply(q[1], q[1], out=tmp)
        np.add(r2, tmp, out=r2)
        np.multiply(q[2], q[2], out=tmp)
        np.add(r2, tmp, out=r2)
        # s = gm / (r2 * sqrt(r2))
        np.sqrt(r2, out=tmp)
        np.multiply(tmp, r2, out=tmp)
        np.divide(gm, tmp, out=s)
        # a = -s * q  ==  (-s) * q exactly
        np.negative(s, out=s)
        np.multiply(q, s, out=a)

    force()
    for _ in range(steps):
        np.multiply(a, hh, out=kick)
        v += kick
        np.multiply(v, h, out=kick)
        q += kick
        force()
        np.multiply(a, hh, out=kick)
        v += kick
    out = np.empty_like(y)
    out[:, :3] = q.T
    out[:, 3:] = v.T
    return out


def leapfrog(y0, steps: int, dt: float, *, gm: float = 1.0, repeats: int = 3,
             warmup: int = 1) -> PeerResult:
    """KDK leapfrog in numpy, vectorised over the n orbits (one force eval per step)."""
    y = as_states(y0)
    steps, dt = check_steps_dt(steps, dt)
    timing, final = measure(lambda: _kdk(y, steps, dt, float(gm)), repeats=repeats, warmup=warmup)
    return PeerResult(name="numpy-leapfrog", final=final, timing=timing, n=y.shape[0], steps=steps,
                      dt=dt, energy_error=energy_error(y, final, gm),
                      info={"method": "leapfrog", "numpy": np.__version__,
                            "force_evals_per_step": 1})
