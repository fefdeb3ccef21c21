"""Shared pieces of the peer benchmarks: result type, Kepler energy, initial orbits.

Units everywhere: G*M = gm = 1, state [x, y, z, vx, vy, vz] of the relative
coordinate, acceleration -gm r/|r|^3. Only numpy is needed here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .timing import Timing

TWO_PI = 2.0 * math.pi
PERIOD = TWO_PI  # period of an a = 1 orbit with gm = 1

# Yoshida (1990) triple jump, the 4th-order composition of KDK leapfrogs.
CBRT2 = 2.0 ** (1.0 / 3.0)
YOSHIDA4_W1 = 1.0 / (2.0 - CBRT2)
YOSHIDA4_W0 = -CBRT2 / (2.0 - CBRT2)


@dataclass
class PeerResult:
    """What every peer function returns.

    final        : (n, 6) final states (same orbit order as the input).
    timing       : Timing of the repeats (median is what to quote).
    n, steps, dt : the problem; `steps * dt` is the integrated time span.
    energy_error : (n,) signed (E - E0)/|E0| of the final states.
    ns_per_orbit_step : median seconds * 1e9 / (n * steps). For adaptive peers
                   (IAS15, heyoka, DOP853) `steps` is the harness's nominal step
                   count over the same span, so the figure is "cost to cover one
                   dt of one orbit"; the real step counts are in `info`.
    info         : anything else (library version, method, real step counts, ...).
    """

    name: str
    final: np.ndarray
    timing: Timing
    n: int
    steps: int
    dt: float
    energy_error: np.ndarray
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def seconds(self) -> float:
        return self.timing.median

    @property
    def ns_per_orbit_step(self) -> float:
        work = self.n * self.steps
        return self.timing.median * 1e9 / work if work else float("nan")

    @property
    def max_abs_energy_error(self) -> float:
        e = np.abs(self.energy_error)
        return float(np.nanmax(e)) if e.size else float("nan")

    @property
    def median_abs_energy_error(self) -> float:
        e = np.abs(self.energy_error)
        return float(np.nanmedian(e)) if e.size else float("nan")

    def summary(self) -> str:
        return (f"{self.name:<34s} {self.ns_per_orbit_step:10.2f} ns/orbit-step   "
                f"max|dE/E| {self.max_abs_energy_error:9.2e}   "
                f"median|dE/E| {self.median_abs_energy_error:9.2e}   "
                f"(median of {len(self.timing.samples)}, spread {self.timing.spread:.0%})")


def missing_reason(lib: str, exc: BaseException | None) -> str | None:
    """One-line reason a peer's library cannot be used (None if it imported)."""
    if exc is None:
        return None
    if isinstance(exc, ModuleNotFoundError) and (exc.name or "").split(".")[0] == lib:
        return f"{lib} not installed: pip install keplerfast[bench]"
    msg = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
    return f"{lib} failed to import ({type(exc).__name__}: {msg}); reinstall: pip install keplerfast[bench]"


def as_states(y0: Any) -> np.ndarray:
    """Validate and return a C-contiguous float64 (n, 6) copy of `y0` ((6,) allowed)."""
    y = np.array(y0, dtype=np.float64, copy=True, order="C")
    if y.ndim == 1:
        y = y[None, :]
    if y.ndim != 2 or y.shape[1] != 6:
        raise ValueError(f"expected states of shape (n, 6), got {np.shape(y0)}")
    if not np.all(np.isfinite(y)):
        raise ValueError("non-finite initial state")
    return y


def check_steps_dt(steps: int, dt: float) -> tuple[int, float]:
    steps_i = int(steps)
    if steps_i != steps or steps_i < 0:
        raise ValueError(f"steps must be an integer >= 0, got {steps!r}")
    dt_f = float(dt)
    if not math.isfinite(dt_f) or dt_f == 0.0:
        raise ValueError(f"dt must be finite and non-zero, got {dt!r}")
    return steps_i, dt_f


def kepler_energy(y: np.ndarray, gm: float = 1.0) -> np.ndarray:
    """Specific orbital energy 1/2 v^2 - gm/r, vectorised over leading axes."""
    y = np.asarray(y, dtype=np.float64)
    r = np.sqrt(np.sum(y[..., :3] ** 2, axis=-1))
    v2 = np.sum(y[..., 3:] ** 2, axis=-1)
    return 0.5 * v2 - gm / r


def energy_error(y0: np.ndarray, y1: np.ndarray, gm: float = 1.0) -> np.ndarray:
    """Signed relative energy error (E1 - E0)/|E0| per orbit (E1 - E0 where E0 == 0)."""
    e0 = kepler_energy(y0, gm)
    e1 = kepler_energy(y1, gm)
    denom = np.where(e0 == 0.0, 1.0, np.abs(e0))
    return (e1 - e0) / denom


def angular_momentum(y: np.ndarray) -> np.ndarray:
    y = np.asarray(y, dtype=np.float64)
    return np.cross(y[..., :3], y[..., 3:])


def make_orbits(n: int, e: float = 0.5, a: float = 1.0, gm: float = 1.0, *,
                seed: int = 12345, phase: str = "random") -> np.ndarray:
    """n bound Kepler orbits of semi-major axis a and eccentricity e, random orientation.

    The orbit normal is uniform on the sphere, the argument of pericentre and the
    node are uniform in [0, 2pi); `phase="random"` draws the mean anomaly uniformly,
    `phase="pericentre"` / `"apocentre"` starts every orbit there.
    Returns (n, 6) float64.
    """
    if not (0.0 <= e < 1.0) or a <= 0 or gm <= 0:
        raise ValueError("need 0 <= e < 1, a > 0, gm > 0")
    rng = np.random.default_rng(seed)
    inc = np.arccos(rng.uniform(-1.0, 1.0, n))
    raan = rng.uniform(0.0, TWO_PI, n)
    argp = rng.uniform(0.0, TWO_PI, n)
    if phase == "random":
        mean_anom = rng.uniform(0.0, TWO_PI, n)
    elif phase == "pericentre":
        mean_anom = np.zeros(n)
    elif phase == "apocentre":
        mean_anom = np.full(n, math.pi)
    else:
        raise ValueError(f"unknown phase {phase!r}")
    # Kepler's equation M = E - e sin E by Newton (start at E = pi for high e)
    ecc_anom = np.where(e > 0.8, np.pi * np.ones(n), mean_anom)
    for _ in range(60):
        f = ecc_anom - e * np.sin(ecc_anom) - mean_anom
        ecc_anom = ecc_anom - f / (1.0 - e * np.cos(ecc_anom))
    cosE, sinE = np.cos(ecc_anom), np.sin(ecc_anom)
    b = a * math.sqrt(1.0 - e * e)
    # perifocal frame
    xp = a * (cosE - e)
    yp = b * sinE
    r = a * (1.0 - e * cosE)
    n_mean = math.sqrt(gm / a**3)
    vxp = -a * n_mean * sinE * a / r
    vyp = b * n_mean * cosE * a / r
    # rotation R3(-raan) R1(-inc) R3(-argp)
    co, so = np.cos(raan), np.sin(raan)
    ci, si = np.cos(inc), np.sin(inc)
    cw, sw = np.cos(argp), np.sin(argp)
    p = np.stack([co * cw - so * sw * ci, so * cw + co * sw * ci, sw * si], axis=-1)
    q = np.stack([-co * sw - so * cw * ci, -so * sw + co * cw * ci, cw * si], axis=-1)
    pos = xp[:, None] * p + yp[:, None] * q
    vel = vxp[:, None] * p + vyp[:, None] * q
    return np.ascontiguousarray(np.concatenate([pos, vel], axis=-1))
