"""Closed-form results for the Kepler problem and the pendulums, and the exact two-body
propagator every integrator is checked against.

Every function here is vectorised, and NaN in is NaN out: a state row (or an element, an
amplitude) holding a NaN, as a stopped orbit's saved rows do, gives NaN in that row of
every result and changes no other row. Physical parameters (gm, length, g, mass) must
still be finite, and an infinite value is refused."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _core
from . import _plan
from . import _validation as check

FloatArray = NDArray[np.float64]

# Below this, an eccentricity or inclination is treated as zero when choosing the
# reference directions of degenerate (circular, equatorial) orbits.
_DEGENERATE = 1e-12


@dataclass(frozen=True)
class Elements:
    """Orbital elements of Kepler states; every field has the batch shape.

    `ell` semi-latus rectum h²/GM, `e` eccentricity, `a` semi-major axis (negative when
    unbound, inf when parabolic), `period` (NaN when unbound, E ≥ 0), `r_peri`, `r_apo`
    (a(1 + e) when bound, so 2a for a radial orbit; inf when unbound), `inclination`, `raan`, `arg_peri`, `true_anomaly` (radians; the node
    line is the x axis for equatorial orbits, the pericentre the node for circular ones),
    `energy` ½v² − GM/r and `h` = |r × v|.
    """

    ell: FloatArray
    e: FloatArray
    a: FloatArray
    period: FloatArray
    r_peri: FloatArray
    r_apo: FloatArray
    inclination: FloatArray
    raan: FloatArray
    arg_peri: FloatArray
    true_anomaly: FloatArray
    energy: FloatArray
    h: FloatArray


def _unit(v: FloatArray) -> FloatArray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.where(n == 0.0, 1.0, n)


def _angle_in_plane(frm: FloatArray, to: FloatArray, normal: FloatArray) -> FloatArray:
    """The angle from `frm` to `to` about `normal`, in [0, 2π)."""
    s = np.einsum("...i,...i", np.cross(frm, to), normal)
    c = np.einsum("...i,...i", frm, to)
    return np.mod(np.arctan2(s, c), 2 * np.pi)


#: A regular Kepler state, computed in place of NaN rows so that they cost no warning
#: and cannot disturb the others; their results are then set to NaN.
_PLACEHOLDER = np.array([1.0, 0.0, 0.0, 0.0, 1.0, 0.0])


def _with_nan_rows(name: str, y: ArrayLike, dim: int) -> tuple[FloatArray, NDArray[np.bool_] | None]:
    """Kepler-like states `(..., dim)`, finite or with NaN rows (a stopped orbit's), as
    (states with each NaN row replaced by a regular one, the mask of those rows or None)."""
    arr = check.state_array(name, y, dim)
    if arr.dtype.kind == "f" and np.isnan(arr).any():
        nan_rows = np.isnan(arr).any(axis=-1)
        filled = np.array(arr, dtype=np.float64)
        filled[nan_rows] = _PLACEHOLDER[:dim]
        return check.finite_states(name, filled), nan_rows
    return check.finite_states(name, arr), None


def _bound_period(gm: float, a: FloatArray, bound: NDArray[np.bool_]) -> FloatArray:
    """T = 2π a √(a/GM) where `bound` (written so that a³ cannot overflow), else NaN."""
    with np.errstate(invalid="ignore", over="ignore"):
        return np.where(bound, 2 * np.pi * a * np.sqrt(np.abs(a) / gm), np.nan)


def elements(gm: float, y: ArrayLike) -> Elements:
    """Orbital elements of Kepler states `y` `(..., 6)` for G(m1 + m2) = gm."""
    gm = check.positive("gm", gm)
    s, nan_rows = _with_nan_rows("y", y, 6)
    r, v = s[..., :3], s[..., 3:]
    rn = np.linalg.norm(r, axis=-1)
    if np.any(rn == 0.0):
        raise ValueError("y: a state has r = 0, where the elements are undefined")
    hv = np.cross(r, v)
    h = np.linalg.norm(hv, axis=-1)
    energy = 0.5 * np.einsum("...i,...i", v, v) - gm / rn
    e_vec = np.cross(v, hv) / gm - r / rn[..., None]
    e = np.linalg.norm(e_vec, axis=-1)
    ell = h**2 / gm
    # Bound is E < 0, decided by the energy: e is 1 to round-off on radial orbits, where
    # ℓ/(1 − e) would be 0/0, while a(1 + e) gives the apocentre 2a.
    bound = energy < 0.0
    with np.errstate(divide="ignore", invalid="ignore"):
        a = np.where(energy == 0.0, np.inf, -gm / (2.0 * energy))
        r_apo = np.where(bound, a * (1.0 + e), np.inf)
    period = _bound_period(gm, a, bound)
    r_peri = ell / (1.0 + e)
    h_hat = _unit(hv)
    inclination = np.arccos(np.clip(h_hat[..., 2], -1.0, 1.0))
    z = np.zeros_like(r)
    z[..., 2] = 1.0
    node = np.cross(z, hv)
    x_axis = np.zeros_like(r)
    x_axis[..., 0] = 1.0
    equatorial = np.linalg.norm(node, axis=-1) <= _DEGENERATE * np.maximum(h, 1e-300)
    node_hat = np.where(equatorial[..., None], x_axis, _unit(node))
    raan = np.where(equatorial, 0.0, np.mod(np.arctan2(node_hat[..., 1], node_hat[..., 0]), 2 * np.pi))
    circular = e <= _DEGENERATE
    peri_hat = np.where(circular[..., None], node_hat, _unit(e_vec))
    arg_peri = np.where(circular, 0.0, _angle_in_plane(node_hat, peri_hat, h_hat))
    true_anomaly = _angle_in_plane(peri_hat, r, h_hat)
    fields = [np.asarray(f, dtype=np.float64) for f in (ell, e, a, period, r_peri, r_apo, inclination, raan, arg_peri, true_anomaly, energy, h)]
    if nan_rows is not None:
        for f in fields:
            f[nan_rows] = np.nan
    return Elements(*fields)


def orbit_radius(ell: ArrayLike, e: ArrayLike, phi: ArrayLike) -> FloatArray:
    """The orbit equation r = ℓ / (1 + e cos φ), φ measured from pericentre."""
    ell_, e_, phi_ = (check.float_array(n, v) for n, v in (("ell", ell), ("e", e), ("phi", phi)))
    return ell_ / (1.0 + e_ * np.cos(phi_))


def kepler_period(gm: float, a: ArrayLike) -> FloatArray:
    """Kepler's third law, T = 2π √(a³/GM) (NaN for a ≤ 0, an unbound orbit, and for a
    parabola's a = inf)."""
    gm = check.positive("gm", gm)
    a = check.float_array("a", a)
    with np.errstate(invalid="ignore"):
        return _bound_period(gm, a, (a > 0) & np.isfinite(a))


def areal_velocity(y: ArrayLike) -> FloatArray:
    """Kepler's second law: dA/dt = |r × v| / 2 for Kepler states `(..., 6)`."""
    s, nan_rows = _with_nan_rows("y", y, 6)
    out = 0.5 * np.linalg.norm(np.cross(s[..., :3], s[..., 3:]), axis=-1)
    if nan_rows is not None:
        out[nan_rows] = np.nan
    return out


def propagate_kepler(gm: float, y0: ArrayLike, t: ArrayLike) -> FloatArray:
    """The exact two-body solution (universal variables) from `y0` `(..., 6)` at time(s)
    `t`: a scalar `t` gives `(..., 6)`, a 1-D `t` of length k gives `(..., k, 6)`."""
    gm = check.positive("gm", gm)
    raw = check.state_array("y0", y0, 6)
    times = check.real_array("t", t)
    if times.ndim > 1:
        raise ValueError(f"t: expected a scalar or a 1-D array of times, got shape {times.shape}")
    n, k = raw.size // 6, max(times.size, 1)
    _plan.propagation_footprint(n, k).check(
        _plan.default_memory_limit(), _plan.DEFAULT_LIMIT, "propagate fewer states or times per call"
    )
    tt = np.ascontiguousarray(times, dtype=np.float64).reshape(-1)
    # One time (the common call) is tested without a ufunc's fixed cost.
    if not (math.isfinite(tt[0]) if tt.size == 1 else np.isfinite(tt).all()):
        raise ValueError("t: every time must be finite")
    # No pass over the states here: the core writes NaN rows for states holding a NaN
    # and finds an infinite value before any work. Copied only when not float64 C order.
    s = np.require(raw, np.float64, ["C_CONTIGUOUS", "ALIGNED"])
    del raw
    out, failed = _core.propagate_kepler(gm, s.reshape(-1, 6), tt)
    if out is None:
        bad = np.unravel_index(failed, s.shape)
        raise ValueError(
            f"y0: every value must be finite; found {s[bad]} at index {tuple(int(i) for i in bad)}"
        )
    if failed:
        raise ValueError(f"y0: the Kepler solver did not converge for {failed} of the states (r = 0?)")
    out = out.reshape(s.shape[:-1] + (tt.size, 6))
    return out[..., 0, :] if times.ndim == 0 else out


def state_from_elements(
    gm: float,
    a: ArrayLike,
    e: ArrayLike,
    inclination: ArrayLike = 0.0,
    raan: ArrayLike = 0.0,
    arg_peri: ArrayLike = 0.0,
    true_anomaly: ArrayLike = 0.0,
) -> FloatArray:
    """Kepler states `(..., 6)` from orbital elements (the inverse of `elements`),
    broadcast over the elements' shapes; angles in radians.

    Bound orbits have 0 ≤ e < 1 and a > 0, unbound ones e > 1 and a < 0 (a parabola,
    e = 1, has no finite a). On a hyperbola the true anomaly must lie between the
    asymptotes, 1 + e cos ν > 0.
    """
    gm = check.positive("gm", gm)
    named = {
        "a": a,
        "e": e,
        "inclination": inclination,
        "raan": raan,
        "arg_peri": arg_peri,
        "true_anomaly": true_anomaly,
    }
    values = {}
    for name, value in named.items():
        arr = check.float_array(name, value)
        if np.isinf(arr).any():
            raise ValueError(f"{name}: every value must be finite (or NaN, which gives a NaN state)")
        values[name] = arr
    a, e, inc, raan, argp, nu = (np.array(v) for v in np.broadcast_arrays(*values.values()))
    nan_rows = np.isnan(a) | np.isnan(e) | np.isnan(inc) | np.isnan(raan) | np.isnan(argp) | np.isnan(nu)
    # NaN elements (a stopped orbit's) give a NaN state; a circular orbit stands in.
    a[nan_rows], e[nan_rows], inc[nan_rows], raan[nan_rows], argp[nan_rows], nu[nan_rows] = 1.0, 0.0, 0.0, 0.0, 0.0, 0.0
    if np.any(e < 0.0):
        raise ValueError(f"e: the eccentricity must be >= 0, got {e[e < 0.0].flat[0]}")
    ell = a * (1.0 - e * e)
    if np.any(ell <= 0.0):
        raise ValueError(
            "a, e: need a > 0 for e < 1 and a < 0 for e > 1 (the semi-latus rectum a(1 - e²) "
            "must be positive; e = 1 has no finite a)"
        )
    denominator = 1.0 + e * np.cos(nu)
    if np.any(denominator <= 0.0):
        raise ValueError("true_anomaly: outside the hyperbola's asymptotes (1 + e cos(true_anomaly) <= 0)")
    r = ell / denominator
    speed = np.sqrt(gm / ell)
    # Perifocal frame (pericentre along x, h along z), rotated by Rz(raan) Rx(i) Rz(argp).
    plane = np.stack(
        [r * np.cos(nu), r * np.sin(nu), -speed * np.sin(nu), speed * (e + np.cos(nu))], axis=-1
    )
    co, so = np.cos(raan), np.sin(raan)
    ci, si = np.cos(inc), np.sin(inc)
    cw, sw = np.cos(argp), np.sin(argp)
    p_hat = np.stack([co * cw - so * sw * ci, so * cw + co * sw * ci, sw * si], axis=-1)
    q_hat = np.stack([-co * sw - so * cw * ci, -so * sw + co * cw * ci, cw * si], axis=-1)
    position = plane[..., 0:1] * p_hat + plane[..., 1:2] * q_hat
    velocity = plane[..., 2:3] * p_hat + plane[..., 3:4] * q_hat
    out = np.concatenate([position, velocity], axis=-1)
    out[nan_rows] = np.nan
    return out


# --- The pendulums ------------------------------------------------------------------


def _positive_values(name: str, value: ArrayLike) -> FloatArray:
    arr = check.float_array(name, value)
    if not np.all(np.isfinite(arr) & (arr > 0.0)):
        raise ValueError(f"{name}: every value must be finite and positive, got {value!r}")
    return arr


def _ellipk(k_complement: FloatArray) -> FloatArray:
    """The complete elliptic integral of the first kind K(k) from k' = √(1 − k²), by
    the arithmetic–geometric mean: K = π / (2 AGM(1, k')). Taking k' (not k) keeps
    full precision as k → 1, where 1 − k² would cancel."""
    a = np.ones_like(k_complement)
    b = np.array(k_complement, dtype=np.float64)
    # The AGM converges quadratically: a dozen rounds reach k' = 1e-300.
    for _ in range(16):
        if np.all(np.abs(a - b) <= 4.0 * np.finfo(np.float64).eps * a):
            break
        a, b = 0.5 * (a + b), np.sqrt(a * b)
    return np.pi / (a + b)


def _data_values(name: str, value: ArrayLike, inside: Any, domain: str) -> tuple[FloatArray, NDArray[np.bool_]]:
    """A data argument (an amplitude, an angle): its values, the mask of its NaNs (a
    stopped orbit's) which give NaN results, and the values with each NaN replaced by
    `domain`'s middle so that it costs no warning. ValueError when another value is
    outside the domain (`inside` tells which are in)."""
    arr = check.float_array(name, value)
    nan = np.isnan(arr)
    if not np.all(inside(arr) | nan):
        raise ValueError(f"{name}: every value must be {domain} (or NaN, which gives NaN), got {value!r}")
    return np.where(nan, _MIDDLE[domain], arr), nan


#: A value inside each domain of a data argument, computed in place of a NaN.
_MIDDLE = {"finite, in [0, pi) (radians)": 1.0, "strictly between 0 and pi/2": 0.5}


def _nan_where(nan: NDArray[np.bool_], x: FloatArray) -> FloatArray:
    """`x` with NaN where `nan`; a scalar stays a numpy scalar, as numpy's own
    functions return it."""
    return np.where(nan, np.nan, x)[()]


def _root_ratio(num: FloatArray, den: FloatArray) -> FloatArray:
    """√(num/den) as √num/√den: no under- or overflow of the ratio where the result is
    representable (e.g. l = 1e-300, g = 1e300)."""
    return np.sqrt(num) / np.sqrt(den)


def pendulum_period(length: ArrayLike, g: ArrayLike, amplitude: ArrayLike) -> FloatArray:
    """The exact period of a simple pendulum swinging to `amplitude` (radians, from
    the bottom; 0 ≤ amplitude < π): T = 4 √(l/g) K(sin(amplitude/2)). Vectorised over
    broadcast arguments; a NaN amplitude gives NaN. At or above π the pendulum goes over
    the top (or balances there) and has no swing period: ValueError."""
    l = _positive_values("length", length)
    gg = _positive_values("g", g)
    amp, nan = _data_values("amplitude", amplitude, lambda x: (x >= 0.0) & (x < np.pi), "finite, in [0, pi) (radians)")
    period = 4.0 * _root_ratio(l, gg) * _ellipk(np.cos(0.5 * amp))
    return _nan_where(nan, period)


def small_angle_period(length: ArrayLike, g: ArrayLike) -> FloatArray:
    """The small-oscillation period of a simple pendulum, T = 2π √(l/g)."""
    return 2.0 * np.pi * _root_ratio(_positive_values("length", length), _positive_values("g", g))


class ConicalPendulum(NamedTuple):
    """The circular motion of a spherical pendulum at the effective-potential minimum
    θ0: its conserved p_φ, its rate φ̇ and its period."""

    p_phi: FloatArray
    phi_dot: FloatArray
    period: FloatArray


def conical_pendulum(length: ArrayLike, g: ArrayLike, theta0: ArrayLike, mass: ArrayLike = 1.0) -> ConicalPendulum:
    """The circular (conical) motion of a spherical pendulum at polar angle θ0
    (0 < θ0 < π/2): p_φ² cos θ0 = m² g l³ sin⁴θ0, φ̇ = p_φ/(m l² sin²θ0) = √(g/(l cos θ0))
    and period 2π √(l cos θ0/g). Vectorised over broadcast arguments; a NaN θ0 gives NaN."""
    l = _positive_values("length", length)
    gg = _positive_values("g", g)
    m = _positive_values("mass", mass)
    th, nan = _data_values("theta0", theta0, lambda x: (x > 0.0) & (x < 0.5 * np.pi), "strictly between 0 and pi/2")
    cos0 = np.cos(th)
    # Square roots taken apart, so that l³ and the ratios cannot under- or overflow.
    p_phi = m * np.sin(th) ** 2 * (np.sqrt(gg) * l * np.sqrt(l) / np.sqrt(cos0))
    phi_dot = _root_ratio(gg, l) / np.sqrt(cos0)
    period = 2.0 * np.pi * (np.sqrt(cos0) * _root_ratio(l, gg))
    return ConicalPendulum(*(_nan_where(nan, x) for x in (p_phi, phi_dot, period)))
