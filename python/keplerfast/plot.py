"""Pictures of trajectories (matplotlib, the optional extra `keplerfast[plot]`).

- `orbit(traj)`: a Kepler-type orbit in its own plane, the focus, and the conic fitted
  to the saved points;
- `energy_error(trajs)`: |ΔE/E0| against time on log axes, one line per trajectory;
- `effective_potential(traj)`: V_eff with the energy level and the turning points, for
  the spherical pendulum (of θ, at the orbit's p_φ) and the Kepler systems (of r, at its h);
- `phase_portrait(traj)`: a pendulum's (θ, θ̇) curve over its energy contours.

Each returns the matplotlib Figure (drawn into `ax` when one is given), made without
pyplot, so no GUI backend is involved; `fig.savefig("out.png")` writes it.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Callable, Sequence

import numpy as np

from . import _validation as check
from .analytic import elements
from .simulation import Trajectory
from .systems import Kepler, RadialKepler, SimplePendulum, SphericalPendulum, TwoBody

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

FloatArray = np.ndarray


def _axes(ax: "Axes | None") -> "Axes":
    try:
        from matplotlib.figure import Figure
    except ImportError:
        raise ImportError("plotting needs matplotlib: pip install keplerfast[plot]") from None
    if ax is not None:
        return ax
    return Figure(figsize=(7.0, 5.0), layout="constrained").add_subplot()


def _figure_of(ax: "Axes") -> "Figure":
    """The top-level Figure holding `ax` (also when it sits in a SubFigure)."""
    from matplotlib.figure import SubFigure

    fig = ax.figure
    return fig.figure if isinstance(fig, SubFigure) else fig


def _orbit_states(traj: Trajectory, index: int) -> FloatArray:
    """The saved states `(n_saved, dim)` of one orbit of the batch (flat index)."""
    if not isinstance(traj, Trajectory):
        raise TypeError(f"traj: expected a keplerfast Trajectory, got {type(traj).__name__}")
    index = check.count("index", index)
    ys = traj.y.reshape(-1, traj.y.shape[-2], traj.y.shape[-1])
    if index >= len(ys):
        raise ValueError(f"index: the trajectory holds {len(ys)} orbit(s), got index {index}")
    return ys[index]


def _relative_cartesian(traj: Trajectory, index: int) -> tuple[Kepler, FloatArray]:
    """The equivalent `Kepler` system and the relative states `(n_saved, 6)` of a
    Kepler, TwoBody or RadialKepler trajectory (NaN rows of a stopped orbit dropped)."""
    s = _orbit_states(traj, index)
    s = s[np.all(np.isfinite(s), axis=-1)]
    system = traj.system
    if isinstance(system, Kepler):
        return system, s
    if isinstance(system, TwoBody):
        _, _, r, v = system.to_relative(s)
        return Kepler(gm=system.G * system.total_mass), np.concatenate([r, v], axis=-1)
    if isinstance(system, RadialKepler):
        r, phi, r_dot, phi_dot = s.T
        c, si = np.cos(phi), np.sin(phi)
        zero = np.zeros_like(r)
        cart = np.stack([r * c, r * si, zero, r_dot * c - r * phi_dot * si, r_dot * si + r * phi_dot * c, zero], axis=-1)
        return Kepler(gm=system.gm, c=system.c), cart
    raise ValueError(f"traj: an orbit picture needs a Kepler, TwoBody or RadialKepler trajectory, got {system.name}")


def _plane_basis(gm: float, y0: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Unit vectors in the orbital plane: towards pericentre (or the start, for a
    circle) and 90° ahead of it along the motion."""
    r, v = y0[:3], y0[3:]
    h = np.cross(r, v)
    if not np.linalg.norm(h) > 0.0:
        raise ValueError("traj: a radial orbit (h = 0) has no orbital plane to draw")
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
    """The orbit `index` of a Kepler-type trajectory in its own plane (pericentre to
    the right), the focus, and the conic fitted to the saved points."""
    system, states = _relative_cartesian(traj, index)
    if len(states) == 0:
        raise ValueError("traj: the orbit has no finite saved state")
    ax = _axes(ax)
    p_hat, q_hat = _plane_basis(system.gm, states[0])
    x, y = states[:, :3] @ p_hat, states[:, :3] @ q_hat
    ax.plot(x, y, ".", ms=2.5, color="C0", label=f"{traj.method}, {len(x)} saved states")
    fit = fit_conic(x, y)
    if fit is None:
        el = elements(system.gm, states[0])
        ell, e, omega, how = float(el.ell), float(el.e), 0.0, "osculating conic at t = 0"
    else:
        (ell, e, omega), how = fit, "fitted conic"
    reach = 1.5 * float(np.max(np.hypot(x, y)))
    phi = np.linspace(-np.pi, np.pi, 2001)
    with np.errstate(divide="ignore"):
        r = ell / (1.0 + e * np.cos(phi))
    r = np.where((r > 0) & (r < reach), r, np.nan)
    ax.plot(r * np.cos(phi + omega), r * np.sin(phi + omega), "-", lw=1.0, color="C1", label=f"{how}: e = {e:.6g}, ℓ = {ell:.6g}")
    ax.plot([0.0], [0.0], marker="*", ms=12, color="k", ls="none", label="focus (centre of mass)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("along pericentre")
    ax.set_ylabel("in plane, 90° ahead")
    ax.set_title(f"{traj.system.name} orbit {index}")
    ax.legend(loc="best", fontsize="small")
    return _figure_of(ax)


def energy_error(trajs: Trajectory | Sequence[Trajectory], ax: "Axes | None" = None) -> "Figure":
    """|ΔE/E0| at the saved states against time, log–log, one line per trajectory
    (the worst orbit of a batch); a dotted line of the same colour marks the monitored
    maximum over every step where the run had `monitor=True`."""
    runs = [trajs] if isinstance(trajs, Trajectory) else list(trajs)
    if not runs or not all(isinstance(t, Trajectory) for t in runs):
        raise TypeError("trajs: expected a Trajectory or a non-empty sequence of them")
    ax = _axes(ax)
    for i, traj in enumerate(runs):
        err = np.abs(traj.energy_error())
        n_orbits = err.size // err.shape[-1]
        worst = np.nanmax(err.reshape(n_orbits, -1), axis=0) if n_orbits > 1 else err.reshape(-1)
        t = np.asarray(traj.t, dtype=float).reshape(-1, err.shape[-1])[0]
        keep = (np.abs(t) > 0) & (worst > 0)
        label = traj.method + (f" (worst of {n_orbits} orbits)" if n_orbits > 1 else "")
        ax.plot(np.abs(t[keep]), worst[keep], "-", lw=1.2, color=f"C{i}", label=label)
        if traj.max_energy_error is not None:
            peak = float(np.nanmax(traj.max_energy_error))
            if peak > 0:
                ax.axhline(peak, ls=":", lw=1.0, color=f"C{i}")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("|t|")
    ax.set_ylabel("|E − E0| / |E0|")
    ax.set_title(f"{runs[0].system.name}: relative energy error")
    ax.legend(loc="best", fontsize="small")
    return _figure_of(ax)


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


def _potential_curve(traj: Trajectory, index: int) -> tuple[Callable[[FloatArray], FloatArray], FloatArray, float, str, str]:
    """(V_eff, grid of q, energy, axis label, what the potential is a function of)."""
    system = traj.system
    if isinstance(system, SphericalPendulum):
        y0 = _orbit_states(traj, index)[0]
        p_phi = float(system.p_phi(y0))
        grid = np.linspace(0.0, np.pi, 4001)[1:-1]

        def v_theta(q: FloatArray) -> FloatArray:
            return system.effective_potential(q, p_phi)

        return v_theta, grid, float(system.energy(y0)), "θ (rad)", f"p_φ = {p_phi:.6g}"
    if not isinstance(system, (Kepler, TwoBody, RadialKepler)):
        raise ValueError(
            f"traj: an effective potential is drawn for the spherical pendulum and the Kepler systems, got {system.name}"
        )
    kepler, states = _relative_cartesian(traj, index)
    y0 = states[0]
    h = float(np.linalg.norm(np.cross(y0[:3], y0[3:])))
    radial = RadialKepler(gm=kepler.gm, c=kepler.c)
    el = elements(kepler.gm, y0)
    r_far = float(el.r_apo) if np.isfinite(el.r_apo) else 5.0 * float(el.r_peri)
    grid = np.geomspace(0.25 * float(el.r_peri), 1.6 * r_far, 4000)

    def v_eff(r: FloatArray) -> FloatArray:
        return radial.effective_potential(r, h)

    return v_eff, grid, float(kepler.energy(y0)), "r", f"h = {h:.6g}"


def effective_potential(traj: Trajectory, index: int = 0, ax: "Axes | None" = None) -> "Figure":
    """The effective potential of orbit `index` (spherical pendulum: V_eff(θ) at its
    p_φ; Kepler, TwoBody, RadialKepler: V_eff(r) at its h, per unit reduced mass), its
    energy level, the turning points where they meet, and the allowed region between."""
    v_eff, grid, energy, q_label, at = _potential_curve(traj, index)
    ax = _axes(ax)
    v = v_eff(grid)
    turning = crossings(v_eff, grid, energy)
    ax.plot(grid, v, "-", color="C0", label=f"V_eff ({at})")
    ax.axhline(energy, color="C1", lw=1.0, label=f"E = {energy:.6g}")
    allowed = v <= energy
    ax.fill_between(grid, v, energy, where=allowed, color="C1", alpha=0.15, label="allowed motion")
    if len(turning):
        ax.plot(turning, np.full_like(turning, energy), "o", color="C3",
                label="turning points " + ", ".join(f"{q:.4g}" for q in turning))
    finite = v[np.isfinite(v)]
    low = float(np.min(finite))
    span = max(energy - low, 1e-12 * max(1.0, abs(energy)))
    ax.set_ylim(low - 0.15 * span, energy + 1.0 * span)
    ax.set_xlabel(q_label)
    ax.set_ylabel("V_eff")
    ax.set_title(f"{traj.system.name}: effective potential")
    ax.legend(loc="best", fontsize="small")
    return _figure_of(ax)


def phase_portrait(traj: Trajectory, index: int = 0, ax: "Axes | None" = None) -> "Figure":
    """A pendulum's (θ, θ̇) curve for orbit `index` over contours of its energy (for
    the spherical pendulum: ½ m l² θ̇² + V_eff(θ) at the orbit's p_φ); the separatrix
    of the simple pendulum, E = m g l, is drawn bold."""
    system = traj.system
    s = _orbit_states(traj, index)
    s = s[np.all(np.isfinite(s), axis=-1)]
    ax = _axes(ax)
    if isinstance(system, SimplePendulum):
        theta, theta_dot = np.mod(s[:, 0] + np.pi, 2 * np.pi) - np.pi, s[:, 1]
        th = np.linspace(-np.pi, np.pi, 361)

        def energy_of(q: FloatArray, w: FloatArray) -> FloatArray:
            return system.energy(np.stack([q, w], axis=-1))

        separatrix = system.mass * system.g * system.length
    elif isinstance(system, SphericalPendulum):
        theta, theta_dot = s[:, 0], s[:, 2]
        p_phi = float(system.p_phi(s[0]))
        th = np.linspace(0.0, np.pi, 361)[1:-1]
        m_l2 = system.mass * system.length**2

        def energy_of(q: FloatArray, w: FloatArray) -> FloatArray:
            return 0.5 * m_l2 * w**2 + system.effective_potential(q, p_phi)

        separatrix = None
    else:
        raise ValueError(f"traj: a phase portrait is drawn for the pendulums, got {system.name}")
    w_max = 1.3 * max(float(np.max(np.abs(theta_dot), initial=0.0)), 2.0 * np.sqrt(abs(system.g) / system.length), 1e-3)
    q, w = np.meshgrid(th, np.linspace(-w_max, w_max, 301))
    levels = energy_of(q, w)
    ax.contour(q, w, levels, levels=14, colors="0.75", linewidths=0.6, linestyles="solid")
    if separatrix is not None and np.min(levels) < separatrix < np.max(levels):
        ax.contour(q, w, levels, levels=[separatrix], colors="0.3", linewidths=1.2)
    # Break the curve where θ wraps from π to −π, so a rotation draws no chord.
    jumps = np.nonzero(np.abs(np.diff(theta)) > np.pi)[0] + 1
    ax.plot(np.insert(theta, jumps, np.nan), np.insert(theta_dot, jumps, np.nan), "-", lw=1.2, color="C0",
            label=f"{traj.method}, orbit {index}")
    ax.plot(theta[:1], theta_dot[:1], "o", color="C3", label="start")
    ax.set_xlabel("θ (rad)")
    ax.set_ylabel("θ̇ (rad/s)")
    ax.set_title(f"{system.name}: phase portrait")
    ax.legend(loc="best", fontsize="small")
    return _figure_of(ax)
