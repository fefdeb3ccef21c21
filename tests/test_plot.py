"""Each picture renders to a real, non-blank PNG with the Agg backend, and the numbers
drawn on it (fitted conic, turning points) are the right ones."""

from __future__ import annotations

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


def test_energy_error_png_with_several_methods_and_a_batch(tmp_path: Path) -> None:
    batch = kf.integrate(kf.Kepler(), np.stack([Y_KEPLER, Y_KEPLER * 1.01]), 2 * np.pi / 400, 2_000, "rk4", save_every=4)
    runs = [kepler_run("leapfrog"), kepler_run("yoshida4"), batch]
    fig = plot.energy_error(runs)
    ax = fig.axes[0]
    assert [line.get_label() for line in ax.get_lines() if not line.get_label().startswith("_")] == [
        "leapfrog", "yoshida4", "rk4 (worst of 2 orbits)"]
    assert (ax.get_xscale(), ax.get_yscale()) == ("log", "log")
    assert_real_png(save(fig, tmp_path / "energy.png"))


def test_effective_potential_kepler_turning_points(tmp_path: Path) -> None:
    traj = kepler_run()
    fig = plot.effective_potential(traj)
    v_eff, grid, energy, _, _ = plot._potential_curve(traj, 0)
    turning = plot.crossings(v_eff, grid, energy)
    el = kf.elements(1.0, Y_KEPLER)
    assert turning == pytest.approx([float(el.r_peri), float(el.r_apo)], rel=1e-9)
    assert_real_png(save(fig, tmp_path / "veff_kepler.png"))


def test_effective_potential_spherical_pendulum(tmp_path: Path) -> None:
    pendulum = kf.SphericalPendulum(length=1.5, g=9.81)
    y0 = [1.0, 0.0, 0.4, 1.7]
    traj = kf.integrate(pendulum, y0, 1e-3, 3_000, save_every=3)
    v_eff, grid, energy, _, _ = plot._potential_curve(traj, 0)
    lo, hi = plot.crossings(v_eff, grid, energy)
    # The bob swings between the turning points, touching them.
    theta = traj.y[:, 0]
    assert lo - 1e-6 <= theta.min() < lo + 0.02 and hi - 0.02 < theta.max() <= hi + 1e-6
    assert_real_png(save(plot.effective_potential(traj), tmp_path / "veff_spherical.png"))


def test_phase_portraits(tmp_path: Path) -> None:
    # A libration and a rotation (θ wraps through ±π).
    swings = kf.integrate(kf.SimplePendulum(), [[2.0, 0.0], [0.0, 7.0]], 1e-2, 600, save_every=1)
    assert_real_png(save(plot.phase_portrait(swings, index=0), tmp_path / "libration.png"))
    assert_real_png(save(plot.phase_portrait(swings, index=1), tmp_path / "rotation.png"))
    spherical = kf.integrate(kf.SphericalPendulum(), [1.0, 0.0, 0.4, 1.7], 1e-3, 3_000, save_every=3)
    assert_real_png(save(plot.phase_portrait(spherical), tmp_path / "spherical_phase.png"))


def test_drawing_into_given_axes() -> None:
    from matplotlib.figure import Figure

    fig = Figure()
    left, right = fig.subplots(1, 2)
    assert plot.orbit(kepler_run(), ax=left) is fig
    assert plot.energy_error(kepler_run(), ax=right) is fig
    assert left.get_lines() and right.get_lines()


def test_wrong_kind_of_trajectory_is_refused() -> None:
    pendulum = kf.integrate(kf.SimplePendulum(), [1.0, 0.0], 1e-2, 10)
    with pytest.raises(ValueError, match="pendulums"):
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
