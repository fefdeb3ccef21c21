"""Pictures of trajectories (matplotlib: `pip install "keplerfast[plot]"`, or
`pip install ".[plot]"` in a source checkout).

- `orbit(traj)`: a Kepler-type orbit in its own plane in units of its semi-major axis,
  the focus, and the conic fitted to the saved points (a radial orbit: r against time);
- `energy_error(trajs)`: |ΔE/E0| against time in units of the period, log y, with its
  running maximum and the monitored maximum over every step, one colour per run;
- `effective_potential(traj)`: V_eff with the energy level, the turning points and the
  allowed region, for the spherical pendulum (of θ at the orbit's p_φ) and the Kepler
  systems (of r at its h);
- `phase_portrait(traj)`: a pendulum's (θ, θ̇) curve over contours of its energy.

Each returns the matplotlib Figure (drawn into `ax` when one is given), made without
pyplot, so no GUI backend is involved: `fig.savefig("out.png")` writes it. `kinds(system)`
lists the pictures that apply to a system. Legends sit outside the axes, clear of the data.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Callable, Sequence

import numpy as np

from . import _validation as check
from ._display import kepler_scales, view
from .analytic import elements
from .simulation import Trajectory
from .systems import Kepler, RadialKepler, SimplePendulum, SphericalPendulum, System

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

FloatArray = np.ndarray

#: Where an error of exactly zero is drawn on a log axis when nothing else sets the floor:
#: below the round-off of any double-precision sum.
ZERO_FLOOR = 1e-17
_CIRCULAR = 1e-9


def _axes(ax: "Axes | None") -> "Axes":
    try:
        from matplotlib.figure import Figure
    except ImportError:
        raise ImportError(
            'plotting needs matplotlib: pip install "keplerfast[plot]" (in a source checkout: pip install ".[plot]")'
        ) from None
    if ax is not None:
        return ax
    return Figure(figsize=(9.0, 5.0), layout="constrained").add_subplot()


def _figure_of(ax: "Axes") -> "Figure":
    """The top-level Figure holding `ax` (also when it sits in a SubFigure)."""
    from matplotlib.figure import SubFigure

    fig = ax.figure
    return fig.figure if isinstance(fig, SubFigure) else fig


def _legend(ax: "Axes") -> None:
    """The legend to the right of the axes, never over the data."""
    ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0, fontsize="small", frameon=False)


def _g(x: float, digits: int = 3) -> str:
    """A number rounded to what it means: 3 significant figures, no trailing zeros."""
    return f"{x:.{digits}g}"


def _eccentricity(e: float) -> str:
    return "e ≈ 0 (circular)" if e < _CIRCULAR else f"e = {_g(e)}"


def _check(traj: object) -> Trajectory:
    if not isinstance(traj, Trajectory):
        raise TypeError(f"traj: expected a keplerfast Trajectory, got {type(traj).__name__}")
    return traj


def n_orbits(traj: Trajectory) -> int:
    """The number of orbits in a trajectory's batch."""
    return int(np.prod(np.shape(traj.final)[:-1], dtype=np.int64))


def _orbit_states(traj: Trajectory, index: int) -> FloatArray:
    """The finite saved states `(n, dim)` of one orbit of the batch (flat index); the
    NaN rows of an orbit that stopped are dropped."""
    _check(traj)
    index = check.count("index", index)
    batch = np.shape(traj.final)[:-1]
    count = n_orbits(traj)
    if index >= count:
        raise ValueError(f"index: the trajectory holds {count} orbit(s) (0 to {count - 1}), got {index}")
    where = np.unravel_index(index, batch) if batch else ()
    # np.asarray: `y` may be an on-disk array, of which only this orbit is read.
    s = np.asarray(traj.y[where], dtype=float)
    return s[np.all(np.isfinite(s), axis=-1)]


_EVENT_MARKERS = ("D", "s", "^", "v")


def _event_marks(traj: Trajectory, index: int) -> list[tuple[int, str, FloatArray]]:
    """The events of orbit `index` by kind, to mark: (kind index, legend label, states)."""
    ev = getattr(traj, "events", None)
    if ev is None or not ev.kinds:
        return []
    mine = ev.select(orbit=index)
    return [(k, f"{kind.label()} ({int(np.sum(mine.event == k))} events)", mine.y[mine.event == k])
            for k, kind in enumerate(ev.kinds) if np.any(mine.event == k)]


def _orbit_times(traj: Trajectory, index: int) -> FloatArray:
    t = np.asarray(traj.t, dtype=float)
    return t if t.ndim == 1 else t.reshape(-1, t.shape[-1])[index]


# --- the Kepler family -------------------------------------------------------------------


def _relative(traj: Trajectory, index: int) -> tuple[Kepler, FloatArray]:
    """The equivalent `Kepler` and the relative Cartesian states `(n, 6)` of one orbit of
    a Kepler-family trajectory."""
    relative = view(traj.system).relative
    if relative is None:
        raise ValueError(f"traj: an orbit is drawn for the Kepler systems, got a {view(traj.system).title} run")
    kepler, states = relative(traj.system, _orbit_states(traj, index))
    if len(states) == 0:
        raise ValueError("traj: the orbit has no finite saved state")
    return kepler, states


def _is_radial(y0: FloatArray) -> bool:
    r, v = y0[:3], y0[3:]
    return bool(np.linalg.norm(np.cross(r, v)) <= 1e-12 * np.linalg.norm(r) * max(np.linalg.norm(v), 1e-300))


def _plane_basis(gm: float, y0: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Unit vectors in the orbital plane: towards pericentre (or the start, for a
    circle) and 90° ahead of it along the motion."""
    r, v = y0[:3], y0[3:]
    h = np.cross(r, v)
    h_hat = h / np.linalg.norm(h)
    e_vec = np.cross(v, h) / gm - r / np.linalg.norm(r)
    p = e_vec if np.linalg.norm(e_vec) > 1e-12 else r
    p_hat = p / np.linalg.norm(p)
    return p_hat, np.cross(h_hat, p_hat)


def fit_conic(x: FloatArray, y: FloatArray) -> tuple[float, float, float] | None:
    """Least-squares conic with a focus at the origin through points (x, y):
    1/r = (1 + e cos(φ − ω)) / ℓ is linear in (1, cos φ, sin φ). Returns (ℓ, e, ω),
    or None with fewer than three points."""
    if len(x) < 3:
        return None
    r = np.hypot(x, y)
    phi = np.arctan2(y, x)
    design = np.stack([np.ones_like(phi), np.cos(phi), np.sin(phi)], axis=-1)
    (a0, b, c), *_ = np.linalg.lstsq(design, 1.0 / r, rcond=None)
    return float(1.0 / a0), float(np.hypot(b, c) / a0), float(np.arctan2(c, b))


def orbit(traj: Trajectory, index: int = 0, ax: "Axes | None" = None) -> "Figure":
    """Orbit `index` of a Kepler-type trajectory in its own plane (pericentre to the
    right), in units of its semi-major axis, with the focus and the conic fitted to the
    saved points. A radial orbit (h = 0) has no plane: its r is drawn against time."""
    kepler, states = _relative(traj, index)
    ax = _axes(ax)
    scales = kepler_scales(kepler, states[0])
    title = view(traj.system).title
    if _is_radial(states[0]):
        t = _orbit_times(traj, index)
        finite = np.all(np.isfinite(_orbit_states_all(traj, index)), axis=-1)
        r = np.linalg.norm(states[:, :3], axis=-1) / scales.length
        ax.plot(t[finite] / scales.time, r, ".-", ms=3, lw=0.8, color="C0", label=f"{traj.method}, {len(r)} saved states")
        ax.axhline(0.0, color="k", lw=0.8, label="the centre (r = 0)")
        ax.set_xlabel(f"t / {scales.time_name}")
        ax.set_ylabel(f"r / {scales.length_name}")
        ax.set_ylim(bottom=min(0.0, float(r.min())) - 0.05 * float(np.ptp(r) or 1.0))
        ax.set_title(f"{title}, radial orbit (h = 0), {traj.method}")
        _legend(ax)
        return _figure_of(ax)
    p_hat, q_hat = _plane_basis(kepler.gm, states[0])
    x, y = states[:, :3] @ p_hat / scales.length, states[:, :3] @ q_hat / scales.length
    ax.plot(x, y, ".", ms=2.5, color="C0", label=f"{traj.method}, {len(x)} saved states")
    fit = fit_conic(x, y)
    if fit is None:
        el = elements(kepler.gm, states[0])
        ell, e, omega, how = float(el.ell) / scales.length, float(el.e), 0.0, "osculating conic at t = 0"
    else:
        (ell, e, omega), how = fit, "fitted conic"
    reach = 1.25 * float(np.max(np.hypot(x, y)))
    phi = np.linspace(-np.pi, np.pi, 2001)
    with np.errstate(divide="ignore"):
        r = ell / (1.0 + e * np.cos(phi))
    r = np.where((r > 0) & (r < reach), r, np.nan)
    ax.plot(r * np.cos(phi + omega), r * np.sin(phi + omega), "-", lw=1.0, color="C1",
            label=f"{how}: {_eccentricity(e)}, ℓ = {_g(ell)} {scales.length_name}")
    ax.plot([0.0], [0.0], marker="*", ms=12, color="k", ls="none", label="focus (centre of mass)")
    for k, label, ys in _event_marks(traj, index):
        _, rel = view(traj.system).relative(traj.system, ys)  # type: ignore[misc]
        ax.plot(rel[:, :3] @ p_hat / scales.length, rel[:, :3] @ q_hat / scales.length, _EVENT_MARKERS[k % 4],
                ms=7, mfc="none", color=f"C{k + 3}", ls="none", label=label)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel(f"along pericentre / {scales.length_name}")
    ax.set_ylabel(f"90° ahead, in the plane / {scales.length_name}")
    e0 = float(elements(kepler.gm, states[0]).e)
    ax.set_title(f"{title} orbit, {_eccentricity(e0)}, {traj.method}")
    _legend(ax)
    return _figure_of(ax)


def _orbit_states_all(traj: Trajectory, index: int) -> FloatArray:
    """All saved states `(n_saved, dim)` of one orbit, NaN rows included."""
    batch = np.shape(traj.final)[:-1]
    where = np.unravel_index(index, batch) if batch else ()
    return np.asarray(traj.y[where], dtype=float)


# --- energy error ------------------------------------------------------------------------


def _time_unit(traj: Trajectory) -> tuple[float, str]:
    """The time unit of a run's plots: the natural one of its first orbit."""
    return view(traj.system).time_unit(traj.system, _orbit_states_all(traj, 0)[0])


def energy_error(trajs: Trajectory | Sequence[Trajectory], ax: "Axes | None" = None) -> "Figure":
    """|ΔE/E0| at the saved states against time (linear, in units of the first run's
    period: P for a Kepler orbit, T₀ = 2π√(l/g) for a pendulum), on a log scale, one
    colour per trajectory (the worst orbit of a batch at each time): the values thin,
    their running maximum bold, and, where the run had `monitor=True`, the maximum over
    every step dashed. An error of exactly zero (always the case at t = 0) is drawn at
    a floor below the data, which the legend names."""
    runs = [trajs] if isinstance(trajs, Trajectory) else list(trajs)
    if not runs or not all(isinstance(t, Trajectory) for t in runs):
        raise TypeError("trajs: expected a Trajectory or a non-empty sequence of them")
    ax = _axes(ax)
    unit, unit_name = _time_unit(runs[0])
    curves = []
    for traj in runs:
        err = np.abs(np.asarray(traj.energy_error(), dtype=float))
        flat = err.reshape(-1, err.shape[-1])
        # fmax ignores NaN (a stopped orbit's rows) without warning about all-NaN columns.
        worst = np.fmax.reduce(flat, axis=0)
        curves.append((traj, _orbit_times(traj, 0) / unit, worst, len(flat)))
    positive = np.concatenate([w[np.isfinite(w) & (w > 0)] for _, _, w, _ in curves])
    peaks = [float(np.nanmax(t.max_energy_error)) for t in runs if t.max_energy_error is not None]
    positive = np.concatenate([positive, [p for p in peaks if p > 0]])
    floor = float(10 ** np.floor(np.log10(positive.min()) - 1)) if len(positive) else ZERO_FLOOR
    for i, (traj, t, worst, n) in enumerate(curves):
        shown = np.where(worst > 0, worst, floor)
        envelope = np.fmax.accumulate(np.where(np.isfinite(shown), shown, floor))
        name = traj.method + (f", worst of {n:,} orbits" if n > 1 else "")
        ax.plot(t, shown, "-", lw=0.5, alpha=0.25, color=f"C{i}")
        ax.plot(t, envelope, "-", lw=1.8, color=f"C{i}", label=f"{name}: running maximum")
        if traj.max_energy_error is not None:
            peak = float(np.nanmax(traj.max_energy_error))
            label = f"{traj.method}: max over every step = {_g(peak, 2)}" if peak > 0 else f"{traj.method}: zero at every step"
            ax.axhline(max(peak, floor), ls="--", lw=1.0, color=f"C{i}", label=label)
    ax.axhline(floor, ls=":", lw=0.8, color="0.5", label=f"zero error, drawn at {floor:.0e}")
    ax.set_yscale("log")
    top = max(float(positive.max()) if len(positive) else floor, floor)
    ax.set_ylim(floor / 3, max(top * 5, floor * 100))
    ends = [float(np.nanmax(t)) for _, t, _, _ in curves if len(t)]
    ax.set_xlim(0.0, max(ends) if ends and max(ends) > 0 else 1.0)
    ax.set_xlabel(f"t / {unit_name}")
    ax.set_ylabel(r"$|E - E_0|\,/\,|E_0|$")
    ax.set_title(f"{view(runs[0].system).title}: relative energy error")
    _legend(ax)
    return _figure_of(ax)


# --- effective potential -----------------------------------------------------------------


@dataclass(frozen=True)
class _Potential:
    v_eff: Callable[[FloatArray], FloatArray]
    grid: FloatArray
    energy: float
    q_name: str          # the axis label of the coordinate
    v_name: str          # the axis label of the potential
    at: str              # what V_eff is taken at, in words
    q_scale: float = 1.0
    v_scale: float = 1.0


def _spherical_potential(traj: Trajectory, index: int) -> _Potential:
    system = traj.system
    assert isinstance(system, SphericalPendulum)
    y0 = _orbit_states(traj, index)[0]
    p_phi = float(system.p_phi(y0))
    mgl = system.mass * abs(system.g) * system.length or 1.0
    return _Potential(
        lambda q: system.effective_potential(q, p_phi), np.linspace(0.0, np.pi, 4001)[1:-1],
        float(system.energy(y0)), "θ (rad)", "V_eff / (m g l)" if system.g else "V_eff", f"p_φ = {_g(p_phi)}",
        v_scale=mgl if system.g else 1.0,
    )


def _kepler_potential(traj: Trajectory, index: int) -> _Potential:
    kepler, states = _relative(traj, index)
    y0 = states[0]
    h = float(np.linalg.norm(np.cross(y0[:3], y0[3:])))
    radial = RadialKepler(gm=kepler.gm, c=kepler.c)
    el = elements(kepler.gm, y0)
    scales = kepler_scales(kepler, y0)
    r_max = float(np.max(np.linalg.norm(states[:, :3], axis=-1)))
    bound = np.isfinite(float(el.a)) and float(el.a) > 0
    # A radial bound orbit turns at r = 2a; others reach at least their farthest saved point.
    r_far = max(r_max, 2 * float(el.a) if bound and _is_radial(y0) else float(el.r_apo) if bound else r_max)
    r_near = float(el.r_peri) if float(el.r_peri) > 0 and not _is_radial(y0) else 1e-3 * r_far
    grid = np.geomspace(0.25 * r_near, 1.6 * r_far, 4000)
    at = "h = 0 (radial orbit)" if _is_radial(y0) else f"h = {_g(h)}"
    return _Potential(
        lambda r: radial.effective_potential(r, h), grid, float(kepler.energy(y0)),
        f"r / {scales.length_name}", f"V_eff / (GM/{scales.length_name})", at,
        q_scale=scales.length, v_scale=kepler.gm / scales.length,
    )


#: The effective potential of each system that has one.
_POTENTIALS: dict[str, Callable[[Trajectory, int], _Potential]] = {
    "SphericalPendulum": _spherical_potential,
    "RadialKepler": _kepler_potential,
    "Kepler": _kepler_potential,
    "TwoBody": _kepler_potential,
}


def crossings(func: Callable[[FloatArray], FloatArray], grid: FloatArray, level: float) -> FloatArray:
    """Where func(q) = level between neighbouring grid points, refined by bisection."""
    f = func(grid) - level
    finite = np.isfinite(f)
    i = np.nonzero(finite[:-1] & finite[1:] & (np.sign(f[:-1]) != np.sign(f[1:])))[0]
    lo, hi = grid[i].copy(), grid[i + 1].copy()
    f_lo = f[i]
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        f_mid = func(mid) - level
        left = np.sign(f_mid) == np.sign(f_lo)
        lo = np.where(left, mid, lo)
        f_lo = np.where(left, f_mid, f_lo)
        hi = np.where(left, hi, mid)
    return 0.5 * (lo + hi)


def _potential_of(traj: Trajectory, index: int) -> _Potential:
    _check(traj)
    make = _POTENTIALS.get(traj.system.name)
    if make is None:
        raise ValueError(
            "traj: an effective potential is drawn for the spherical pendulum and the Kepler systems, "
            f"got a {view(traj.system).title} run"
        )
    return make(traj, index)


def effective_potential(traj: Trajectory, index: int = 0, ax: "Axes | None" = None) -> "Figure":
    """The effective potential of orbit `index` (spherical pendulum: V_eff(θ) at its
    p_φ; Kepler, TwoBody, RadialKepler: V_eff(r) at its h, per unit reduced mass, in
    units of a and GM/a), its energy level, the turning points where they meet, and the
    allowed region between. A radial orbit (h = 0) has V_eff = −GM/r and one turning point."""
    pot = _potential_of(traj, index)
    ax = _axes(ax)
    q = pot.grid / pot.q_scale
    v = pot.v_eff(pot.grid) / pot.v_scale
    energy = pot.energy / pot.v_scale
    turning = crossings(pot.v_eff, pot.grid, pot.energy) / pot.q_scale
    ax.plot(q, v, "-", color="C0", label=f"V_eff at {pot.at}")
    ax.axhline(energy, color="C1", lw=1.0, label=f"E = {_g(energy)}")
    allowed = v <= energy
    ax.fill_between(q, v, energy, where=allowed, color="C1", alpha=0.15, label="allowed motion")
    if len(turning):
        ax.plot(turning, np.full_like(turning, energy), "o", color="C3",
                label="turning points " + ", ".join(_g(t) for t in turning))
    finite = np.isfinite(v)
    low = float(np.min(v[finite & allowed], initial=np.min(v[finite])))
    if len(turning) < 2:
        # Unbounded below (a radial orbit's −GM/r): show the energy's own scale, not −∞.
        low = max(low, energy - 4.0 * max(abs(energy), 1e-300))
    span = max(energy - low, 1e-12 * max(1.0, abs(energy)))
    ax.set_ylim(low - 0.15 * span, energy + 0.8 * span)
    lo, hi = float(q[0]), float(q[-1])
    if len(turning) >= 2:
        # Fitted to the motion: the allowed region and as much again on either side.
        width = float(turning[-1] - turning[0])
        lo, hi = max(lo, float(turning[0]) - 0.6 * width), min(hi, float(turning[-1]) + 0.6 * width)
    if lo > 0 and hi / lo > 30:
        # A radial orbit's grid reaches down towards the centre.
        ax.set_xscale("log")
    ax.set_xlim(lo, hi)
    ax.set_xlabel(pot.q_name)
    ax.set_ylabel(pot.v_name)
    ax.set_title(f"{view(traj.system).title}: effective potential, {traj.method}")
    _legend(ax)
    return _figure_of(ax)


# --- phase portraits ---------------------------------------------------------------------


@dataclass(frozen=True)
class _Phase:
    theta: FloatArray
    theta_dot: FloatArray
    energy_of: Callable[[FloatArray, FloatArray], FloatArray]
    theta_range: tuple[float, float]
    separatrix: float | None
    about: str   # the orbit in words, for the title


def _fitted(lo: float, hi: float, margin: float, bounds: tuple[float, float]) -> tuple[float, float]:
    span = max(hi - lo, 1e-6)
    return max(bounds[0], lo - margin * span), min(bounds[1], hi + margin * span)


def _simple_phase(traj: Trajectory, s: FloatArray) -> _Phase:
    system = traj.system
    assert isinstance(system, SimplePendulum)
    theta = np.mod(s[:, 0] + np.pi, 2 * np.pi) - np.pi
    rotates = bool(np.any(np.abs(np.diff(theta)) > np.pi))
    return _Phase(
        theta, s[:, 1],
        lambda q, w: system.energy(np.stack([q, w], axis=-1)),
        (-np.pi, np.pi) if rotates else _fitted(float(theta.min()), float(theta.max()), 0.15, (-np.pi, np.pi)),
        system.mass * system.g * system.length,
        f"θ₀ = {_g(float(s[0, 0]))} rad",
    )


def _spherical_phase(traj: Trajectory, s: FloatArray) -> _Phase:
    system = traj.system
    assert isinstance(system, SphericalPendulum)
    p_phi = float(system.p_phi(s[0]))
    m_l2 = system.mass * system.length**2
    return _Phase(
        s[:, 0], s[:, 2],
        lambda q, w: 0.5 * m_l2 * w**2 + system.effective_potential(q, p_phi),
        _fitted(float(s[:, 0].min()), float(s[:, 0].max()), 0.15, (1e-6, np.pi - 1e-6)),
        None,
        f"p_φ = {_g(p_phi)}",
    )


#: The phase portrait of each system that has one: (θ, θ̇) and its energy on that plane.
_PHASES: dict[str, Callable[[Trajectory, FloatArray], _Phase]] = {
    "SimplePendulum": _simple_phase,
    "SphericalPendulum": _spherical_phase,
}


def phase_portrait(traj: Trajectory, index: int = 0, ax: "Axes | None" = None) -> "Figure":
    """A pendulum's (θ, θ̇) curve for orbit `index` over contours of its energy (for
    the spherical pendulum: ½ m l² θ̇² + V_eff(θ) at the orbit's p_φ), θ̇ in units of
    ω₀ = √(g/l); the separatrix of the simple pendulum, E = m g l, is drawn bold where it
    falls in the picture. The ranges fit the curve."""
    _check(traj)
    make = _PHASES.get(traj.system.name)
    if make is None:
        raise ValueError(f"traj: a phase portrait is drawn for the pendulums, got a {view(traj.system).title} run")
    system = traj.system
    phase = make(traj, _orbit_states(traj, index))
    ax = _axes(ax)
    g, length = float(getattr(system, "g")), float(getattr(system, "length"))
    omega0 = np.sqrt(abs(g) / length) if g else 1.0
    w_name = r"$\dot\theta\,/\,\omega_0$,  $\omega_0 = \sqrt{|g|/l}$" if g else r"$\dot\theta$ (rad per time unit)"
    w_max = 1.15 * max(float(np.max(np.abs(phase.theta_dot), initial=0.0)), 1e-3 * omega0)
    q, w = np.meshgrid(np.linspace(*phase.theta_range, 301), np.linspace(-w_max, w_max, 301))
    levels = phase.energy_of(q, w)
    ax.contour(q, w / omega0, levels, levels=14, colors="0.8", linewidths=0.6, linestyles="solid")
    if phase.separatrix is not None and np.min(levels) < phase.separatrix < np.max(levels):
        ax.contour(q, w / omega0, levels, levels=[phase.separatrix], colors="0.3", linewidths=1.2)
        ax.plot([], [], "-", color="0.3", lw=1.2, label="separatrix, E = m g l")
    theta, theta_dot = phase.theta, phase.theta_dot / omega0
    # Break the curve where θ wraps from π to −π, so a rotation draws no chord.
    jumps = np.nonzero(np.abs(np.diff(theta)) > np.pi)[0] + 1
    ax.plot(np.insert(theta, jumps, np.nan), np.insert(theta_dot, jumps, np.nan), "-", lw=1.2, color="C0",
            label=f"{traj.method}, {len(theta)} saved states")
    ax.plot(theta[:1], theta_dot[:1], "o", color="C3", label="start")
    for k, label, ys in _event_marks(traj, index):
        marked = make(traj, ys)
        ax.plot(marked.theta, marked.theta_dot / omega0, _EVENT_MARKERS[k % 4], ms=7, mfc="none",
                color=f"C{k + 4}", ls="none", label=label)
    ax.set_xlim(*phase.theta_range)
    ax.set_ylim(-w_max / omega0, w_max / omega0)
    ax.set_xlabel("θ (rad)")
    ax.set_ylabel(w_name)
    ax.set_title(f"{view(system).title}, {phase.about}, {traj.method}: phase portrait")
    _legend(ax)
    return _figure_of(ax)


def kinds(system: System | type[System]) -> list[str]:
    """The pictures that apply to `system`, the one drawn by default first."""
    found = []
    if system.name in _PHASES:
        found.append("phase")
    if view(system).relative is not None:
        found.append("orbit")
    found.append("energy")
    if system.name in _POTENTIALS:
        found.append("potential")
    return found
