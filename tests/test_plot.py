"""Each picture renders to a real, non-blank PNG with the Agg backend, and the numbers
drawn on it (fitted conic, turning points) are the right ones."""

from __future__ import annotations

import re
import sys
from pathlib import Path

import numpy as np
import pytest

import keplerfast as kf

import matplotlib  # noqa: E402  (the test extra installs matplotlib)
matplotlib.use("Agg")
from matplotlib.image import imread  # noqa: E402

from keplerfast import plot  # noqa: E402

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def assert_real_png(path: Path) -> None:
    data = path.read_bytes()
    assert data[:8] == PNG_SIGNATURE
    assert len(data) > 10_000
    pixels = imread(path)[..., :3]
    assert pixels.std() > 0.02, "the image is blank"
    # Lines in several colours, not a single flat fill.
    assert len(np.unique((pixels * 15).round().reshape(-1, 3), axis=0)) > 10


def save(fig: object, path: Path) -> Path:
    fig.savefig(path, dpi=80)  # type: ignore[attr-defined]
    return path


Y_KEPLER = kf.state_from_elements(1.0, 1.0, 0.6, 0.4, 0.3, 1.1, 0.2)


def kepler_run(method: str = "yoshida4", **kwargs: object) -> kf.Trajectory:
    return kf.integrate(kf.Kepler(), Y_KEPLER, 2 * np.pi / 400, 2_000, method, save_every=4, monitor=True, **kwargs)


def test_orbit_png(tmp_path: Path) -> None:
    assert_real_png(save(plot.orbit(kepler_run()), tmp_path / "orbit.png"))


def test_orbit_of_two_body_and_radial_kepler(tmp_path: Path) -> None:
    two = kf.TwoBody(m1=1.0, m2=0.25)
    y = two.from_relative([0.0, 0.0, 0.0], [0.05, 0.0, 0.0], Y_KEPLER[:3], Y_KEPLER[3:] * np.sqrt(1.25))
    assert_real_png(save(plot.orbit(kf.integrate(two, y, 1e-2, 1_000, save_every=5)), tmp_path / "two.png"))
    radial = kf.integrate(kf.RadialKepler(), [0.4, 0.0, 0.0, 5.0], 1e-3, 8_000, save_every=20)
    assert_real_png(save(plot.orbit(radial), tmp_path / "radial.png"))


def test_fitted_conic_recovers_the_orbit() -> None:
    exact = kf.propagate_kepler(1.0, kf.state_from_elements(1.0, 1.3, 0.7, arg_peri=0.9), np.linspace(0, 5, 40))
    ell, e, omega = plot.fit_conic(exact[:, 0], exact[:, 1])
    assert e == pytest.approx(0.7, rel=1e-9)
    assert ell == pytest.approx(1.3 * (1 - 0.7**2), rel=1e-9)
    assert omega == pytest.approx(0.9, abs=1e-9)


def labelled(ax: object) -> list[str]:
    return [line.get_label() for line in ax.get_lines() if not line.get_label().startswith("_")]  # type: ignore[attr-defined]


def assert_publishable(fig: object) -> None:
    """Every axis says what it shows (with a unit or the scale it is in), the title is in
    words, and the legend sits outside the axes, clear of the data."""
    fig.canvas.draw()  # type: ignore[attr-defined]
    for ax in fig.axes:  # type: ignore[attr-defined]
        if not ax.get_lines() and not ax.collections:
            continue
        assert ax.get_xlabel() and ax.get_ylabel()
        for label in (ax.get_xlabel(), ax.get_ylabel()):
            assert any(unit in label for unit in ("/", "(rad", "rad)")), label
        title = ax.get_title()
        assert title and not any(name in title for name in ("Kepler(", "SimplePendulum", "TwoBody", "RadialKepler"))
        assert not re.search(r"\d\.\d{5,}", title + " ".join(labelled(ax))), "numbers rounded to meaning"
        legend = ax.get_legend()
        assert legend is not None
        box, frame = legend.get_window_extent(), ax.get_window_extent()
        assert box.x0 >= frame.x1 - 1, "the legend lies outside the axes"


def test_orbit_labels_and_title() -> None:
    fig = plot.orbit(kepler_run())
    assert_publishable(fig)
    ax = fig.axes[0]
    assert ax.get_title() == "Kepler problem orbit, e = 0.6, yoshida4"
    assert ax.get_xlabel().endswith("/ a") and ax.get_ylabel().endswith("/ a")
    # In units of a: pericentre at 1 − e = 0.4, apocentre at −(1 + e) = −1.6.
    x = ax.get_lines()[0].get_xdata()
    assert x.max() == pytest.approx(0.4, rel=1e-2) and x.min() == pytest.approx(-1.6, rel=1e-2)
    assert "fitted conic: e = 0.6, ℓ = 0.64 a" in labelled(ax)


def test_energy_error_against_linear_time_with_envelopes(tmp_path: Path) -> None:
    batch = kf.integrate(kf.Kepler(), np.stack([Y_KEPLER, Y_KEPLER * 1.01]), 2 * np.pi / 400, 2_000, "rk4", save_every=4)
    runs = [kepler_run("leapfrog"), kepler_run("yoshida4"), batch]
    fig = plot.energy_error(runs)
    assert_publishable(fig)
    ax = fig.axes[0]
    labels = labelled(ax)
    assert labels[:2] == ["leapfrog: running maximum", f"leapfrog: max over every step = {runs[0].max_energy_error:.2g}"]
    assert "rk4, worst of 2 orbits: running maximum" in labels
    assert labels[-1].startswith("zero error, drawn at ")
    assert (ax.get_xscale(), ax.get_yscale()) == ("linear", "log")
    assert ax.get_xlabel() == "t / P"
    # t = 0 is drawn (at the floor), and the time axis ends where the run does: 5 periods.
    envelope = ax.get_lines()[1]
    assert envelope.get_xdata()[0] == 0.0 and ax.get_xlim() == pytest.approx((0.0, 5.0))
    assert np.all(np.diff(envelope.get_ydata()) >= 0), "a running maximum never falls"
    worst = np.abs(runs[0].energy_error()).max()
    assert envelope.get_ydata()[-1] == worst and ax.get_ylim()[1] > worst
    assert_real_png(save(fig, tmp_path / "energy.png"))


@pytest.mark.parametrize(
    "system, y0",
    [(kf.SimplePendulum(), [0.0, 0.0]), (kf.RadialKepler(), [1.0, 0.0, 0.0, 1.0])],
    ids=["pendulum-at-rest", "circular-radial-kepler"],
)
def test_zero_energy_error_is_drawn_at_the_floor(tmp_path: Path, system: kf.System, y0: list[float]) -> None:
    traj = kf.integrate(system, y0, 1e-2, 500, save_every=5, monitor=True)
    assert np.all(traj.energy_error() == 0.0)
    fig = plot.energy_error(traj)
    ax = fig.axes[0]
    floor = plot.ZERO_FLOOR
    assert ax.get_ylim()[0] < floor < ax.get_ylim()[1]
    assert np.all(ax.get_lines()[0].get_ydata() == floor)
    assert f"zero error, drawn at {floor:.0e}" in labelled(ax) and "yoshida4: zero at every step" in labelled(ax)
    assert_publishable(fig)
    assert_real_png(save(fig, tmp_path / "zero.png"))


def test_radial_orbits_are_drawn(tmp_path: Path) -> None:
    # From rest at r = 1 (a = 1/2): falls into the centre.
    fall = kf.integrate(kf.Kepler(), [1.0, 0.0, 0.0, 0.0, 0.0, 0.0], 1e-3, 3_000, save_every=10)
    fig = plot.orbit(fall)
    assert_publishable(fig)
    ax = fig.axes[0]
    assert "radial orbit (h = 0)" in ax.get_title() and ax.get_ylabel() == "r / a" and ax.get_xlabel() == "t / P"
    assert ax.get_lines()[0].get_ydata()[0] == pytest.approx(2.0)   # r = 1 = 2a
    assert_real_png(save(fig, tmp_path / "radial_orbit.png"))
    for traj in (fall, kf.integrate(kf.RadialKepler(), [1.0, 0.0, -0.1, 0.0], 1e-3, 3_000, save_every=10)):
        fig = plot.effective_potential(traj)
        assert_publishable(fig)
        ax = fig.axes[0]
        assert "h = 0 (radial orbit)" in labelled(ax)[0]
        # One turning point, the apocentre at 2a; the y range is the energy's own scale.
        (turning,) = [line for line in ax.get_lines() if line.get_label().startswith("turning points")]
        assert turning.get_xdata()[0] == pytest.approx(2.0, rel=1e-6)   # r_apo = 2a
        bottom, top = ax.get_ylim()
        assert -10 < bottom < -1 and top > -1
        assert_real_png(save(fig, tmp_path / "radial_potential.png"))


def test_effective_potential_kepler_turning_points(tmp_path: Path) -> None:
    traj = kepler_run()
    fig = plot.effective_potential(traj)
    assert_publishable(fig)
    pot = plot._potential_of(traj, 0)
    turning = plot.crossings(pot.v_eff, pot.grid, pot.energy)
    el = kf.elements(1.0, Y_KEPLER)
    assert turning == pytest.approx([float(el.r_peri), float(el.r_apo)], rel=1e-9)
    ax = fig.axes[0]
    assert ax.get_xlabel() == "r / a" and ax.get_ylabel() == "V_eff / (GM/a)"
    assert "turning points 0.4, 1.6" in labelled(ax)
    assert_real_png(save(fig, tmp_path / "veff_kepler.png"))


def test_effective_potential_spherical_pendulum(tmp_path: Path) -> None:
    pendulum = kf.SphericalPendulum(length=1.5, g=9.81)
    y0 = [1.0, 0.0, 0.4, 1.7]
    traj = kf.integrate(pendulum, y0, 1e-3, 3_000, save_every=3)
    pot = plot._potential_of(traj, 0)
    lo, hi = plot.crossings(pot.v_eff, pot.grid, pot.energy)
    # The bob swings between the turning points, touching them.
    theta = traj.y[:, 0]
    assert lo - 1e-6 <= theta.min() < lo + 0.02 and hi - 0.02 < theta.max() <= hi + 1e-6
    fig = plot.effective_potential(traj)
    assert_publishable(fig)
    # The θ range is fitted to the motion, not the whole [0, π].
    left, right = fig.axes[0].get_xlim()
    assert left <= lo and right >= hi and right - left <= 2.3 * (hi - lo)
    assert_real_png(save(fig, tmp_path / "veff_spherical.png"))


def test_phase_portraits(tmp_path: Path) -> None:
    # A libration and a rotation (θ wraps through ±π).
    swings = kf.integrate(kf.SimplePendulum(), [[2.0, 0.0], [0.0, 7.0]], 1e-2, 600, save_every=1)
    libration = plot.phase_portrait(swings, index=0)
    assert_publishable(libration)
    ax = libration.axes[0]
    assert ax.get_title() == "simple pendulum, θ₀ = 2 rad, yoshida4: phase portrait"
    assert "separatrix, E = m g l" in labelled(ax)
    assert_real_png(save(libration, tmp_path / "libration.png"))
    rotation = plot.phase_portrait(swings, index=1)
    assert rotation.axes[0].get_xlim() == pytest.approx((-np.pi, np.pi))
    assert_real_png(save(rotation, tmp_path / "rotation.png"))
    spherical = kf.integrate(kf.SphericalPendulum(), [1.0, 0.0, 0.4, 1.7], 1e-3, 3_000, save_every=3)
    fig = plot.phase_portrait(spherical)
    assert_publishable(fig)
    ax = fig.axes[0]
    # Ranges fit the curve: θ̇ (in units of ω0) to within 15 %, θ to within its span.
    omega0 = np.sqrt(9.81)
    top = np.abs(spherical.y[:, 2]).max() / omega0
    assert ax.get_ylim()[1] == pytest.approx(1.15 * top)
    span = np.ptp(spherical.y[:, 0])
    assert ax.get_xlim()[1] - ax.get_xlim()[0] <= 1.31 * span
    assert_real_png(save(fig, tmp_path / "spherical_phase.png"))


def test_two_body_orbit_is_drawn_in_units_of_its_relative_orbit() -> None:
    two = kf.TwoBody(m1=1.0, m2=0.25)
    y = two.from_relative([0.0, 0.0, 0.0], [0.05, 0.0, 0.0], Y_KEPLER[:3], Y_KEPLER[3:] * np.sqrt(1.25))
    fig = plot.orbit(kf.integrate(two, y, 1e-2, 1_000, save_every=5))
    assert_publishable(fig)
    assert fig.axes[0].get_title() == "two-body problem orbit, e = 0.6, yoshida4"


def test_kinds_follow_the_systems() -> None:
    assert plot.kinds(kf.Kepler) == ["orbit", "energy", "potential"]
    assert plot.kinds(kf.TwoBody) == ["orbit", "energy", "potential"]
    assert plot.kinds(kf.RadialKepler) == ["orbit", "energy", "potential"]
    assert plot.kinds(kf.SimplePendulum) == ["phase", "energy"]
    assert plot.kinds(kf.SphericalPendulum) == ["phase", "energy", "potential"]


def test_drawing_into_given_axes() -> None:
    from matplotlib.figure import Figure

    fig = Figure()
    left, right = fig.subplots(1, 2)
    assert plot.orbit(kepler_run(), ax=left) is fig
    assert plot.energy_error(kepler_run(), ax=right) is fig
    assert left.get_lines() and right.get_lines()


def test_wrong_kind_of_trajectory_is_refused() -> None:
    pendulum = kf.integrate(kf.SimplePendulum(), [1.0, 0.0], 1e-2, 10)
    with pytest.raises(ValueError, match="pendulums, got a Kepler problem run"):
        plot.phase_portrait(kepler_run())
    with pytest.raises(ValueError, match="Kepler"):
        plot.orbit(pendulum)
    with pytest.raises(ValueError, match="spherical pendulum and the Kepler"):
        plot.effective_potential(pendulum)
    with pytest.raises(ValueError, match="index"):
        plot.orbit(kepler_run(), index=3)
    with pytest.raises(TypeError, match="Trajectory"):
        plot.energy_error([])


def test_missing_matplotlib_says_what_to_install(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "matplotlib.figure", None)
    with pytest.raises(ImportError, match=r"keplerfast\[plot\]"):
        plot.orbit(kepler_run())
