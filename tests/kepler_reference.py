"""An independent extended-precision reference for the exact Kepler flow (mpmath).

Universal variables with the closed-form G-functions (cos/cosh of the anomaly, no series)
at 50 significant digits, Kepler's equation solved by bracketed Newton in mpmath: none of
the double-precision solver's formulas, starters or safeguards are shared. The double
inputs are taken exactly, so the reference is the flow of exactly the state given.
"""

from __future__ import annotations

import mpmath as mp

DIGITS = 50


def _g(beta, s):
    """G0..G3 at s: closed forms, the branch by the sign of beta (beta = 0: parabola)."""
    if beta > 0:
        sb = mp.sqrt(beta)
        x = sb * s
        return mp.cos(x), mp.sin(x) / sb, (1 - mp.cos(x)) / beta, (s - mp.sin(x) / sb) / beta
    if beta < 0:
        sb = mp.sqrt(-beta)
        x = sb * s
        return mp.cosh(x), mp.sinh(x) / sb, (mp.cosh(x) - 1) / -beta, (mp.sinh(x) / sb - s) / -beta
    return mp.mpf(1), s, s * s / 2, s ** 3 / 6


def flow(gm: float, y0, t: float) -> list[float]:
    """The state (6 floats, correctly rounded) after time t from y0, for GM = gm."""
    with mp.workdps(DIGITS):
        gm_ = mp.mpf(gm)
        r0 = [mp.mpf(float(c)) for c in y0[:3]]
        v0 = [mp.mpf(float(c)) for c in y0[3:6]]
        t_ = mp.mpf(t)
        rn = mp.sqrt(sum(c * c for c in r0))
        eta = sum(a * b for a, b in zip(r0, v0))
        beta = 2 * gm_ / rn - sum(c * c for c in v0)
        zeta = gm_ - beta * rn
        if beta > 0:
            # the flow is periodic: reduce t exactly (in extended precision) to one period
            period = 2 * mp.pi * gm_ / beta ** mp.mpf(1.5)
            t_ = t_ - period * mp.nint(t_ / period)

        def kepler(s):
            g = _g(beta, s)
            return rn * s + eta * g[2] + zeta * g[3] - t_, rn + eta * g[1] + zeta * g[2]

        # bracket: F is increasing (F' = r > 0); expand from 0 until the sign changes
        lo, hi = mp.mpf(0), mp.mpf(0)
        step = abs(t_) / rn
        direction = 1 if t_ > 0 else -1
        while True:
            hi = direction * step
            if (kepler(hi)[0] > 0) == (direction > 0):
                break
            lo, step = hi, 2 * step
        a, b = (lo, hi) if direction > 0 else (hi, lo)
        s = (a + b) / 2
        for _ in range(400):
            f, fp = kepler(s)
            if f < 0:
                a = s
            else:
                b = s
            nxt = s - f / fp
            if not (a < nxt < b):
                nxt = (a + b) / 2
            if abs(nxt - s) <= mp.mpf(10) ** (-DIGITS + 5) * (1 + abs(s)):
                s = nxt
                break
            s = nxt
        g0, g1, g2, g3 = _g(beta, s)
        r = rn + eta * g1 + zeta * g2
        f1, g = -gm_ * g2 / rn, rn * g1 + eta * g2
        fd, gd1 = -gm_ * g1 / (rn * r), -gm_ * g2 / r
        pos = [a + f1 * a + g * b for a, b in zip(r0, v0)]
        vel = [b + fd * a + gd1 * b for a, b in zip(r0, v0)]
        return [float(c) for c in pos + vel]
