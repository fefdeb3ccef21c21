"""The simple and spherical pendulums from integrated trajectories: the simple pendulum's exact period
(complete elliptic integral) and its small-angle limit, and the spherical pendulum's
conserved p_φ, its conical motion, and its regular passage through and near the pole."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy.special import ellipj, ellipk

import keplerfast as kf

G = 9.81

# ---------------------------------------------------------------------------------
# The simple pendulum


def zero_crossings(t: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Times where θ falls through zero, linearly interpolated between saved states
    (θ̈ = 0 there, so the interpolation error is third order in the spacing)."""
    i = np.nonzero((theta[:-1] > 0.0) & (theta[1:] <= 0.0))[0]
    return t[i] + (t[i + 1] - t[i]) * theta[i] / (theta[i] - theta[i + 1])


AMPLITUDES = [0.1, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0]


@pytest.mark.parametrize("amplitude", AMPLITUDES)
def test_integrated_period_is_the_elliptic_integral(amplitude: float) -> None:
    length = 0.8
    exact = 4.0 * np.sqrt(length / G) * ellipk(np.sin(amplitude / 2) ** 2)
    dt = 1e-3
    traj = kf.integrate(kf.SimplePendulum(length=length, g=G), [amplitude, 0.0], dt, int(3.2 * exact / dt), save_every=1)
    crossings = zero_crossings(traj.t, traj.y[:, 0])
    assert len(crossings) == 3
    measured = np.diff(crossings)
    assert measured == pytest.approx(exact, rel=1e-8)
    # and the closed form the package ships agrees with scipy's K
    assert kf.pendulum_period(length, G, amplitude) == pytest.approx(exact, rel=1e-14)


def test_small_swings_have_the_small_angle_period() -> None:
    dt = 1e-3
    t_small = kf.small_angle_period(1.0, G)
    assert t_small == pytest.approx(2 * np.pi / np.sqrt(G), rel=1e-15)
    traj = kf.integrate(kf.SimplePendulum(), [1e-3, 0.0], dt, int(2.2 * t_small / dt), save_every=1)
    measured = np.diff(zero_crossings(traj.t, traj.y[:, 0]))
    # T = T0 (1 + θ0²/16 + …): 6e-8 above the small-angle period at θ0 = 1e-3.
    assert measured == pytest.approx(t_small * (1 + 1e-6 / 16), rel=1e-9)


def test_period_grows_from_the_small_angle_limit_as_the_series_says() -> None:
    amp = np.array([1e-4, 0.01, 0.05, 0.1])
    series = kf.small_angle_period(2.0, 3.0) * (1 + amp**2 / 16 + 11 * amp**4 / 3072 + 173 * amp**6 / 737280)
    assert kf.pendulum_period(2.0, 3.0, amp) == pytest.approx(series, rel=1e-14)


def test_pendulum_period_matches_scipy_over_the_whole_range_and_broadcasts() -> None:
    amp = np.linspace(0.0, np.nextafter(np.pi, 0.0), 41)
    length = np.array([[0.5], [2.0]])
    got = kf.pendulum_period(length, G, amp)
    assert got.shape == (2, 41)
    # scipy's ellipk takes m = k²; at the last amplitude 1 − m rounds, so compare
    # through the complement ellipkm1(1 − m) = K(m), which scipy evaluates exactly.
    from scipy.special import ellipkm1

    want = 4 * np.sqrt(length / G) * ellipkm1(np.cos(amp / 2) ** 2)
    np.testing.assert_allclose(got, want, rtol=1e-14)


def test_the_swing_follows_the_exact_jacobi_solution() -> None:
    # θ(t) = 2 arcsin(k sn(K − ω0 t, k)) from rest at θ0, k = sin(θ0/2), ω0 = √(g/l).
    theta0, length = 2.0, 1.3
    k2 = np.sin(theta0 / 2) ** 2
    w0 = np.sqrt(G / length)
    traj = kf.integrate(kf.SimplePendulum(length=length), [theta0, 0.0], 1e-3, 5000, method="yoshida6", save_every=50)
    sn = ellipj(ellipk(k2) - w0 * traj.t, k2)[0]
    np.testing.assert_allclose(traj.y[:, 0], 2 * np.arcsin(np.sqrt(k2) * sn), atol=1e-11)


@pytest.mark.parametrize("method", ["leapfrog", "yoshida4", "yoshida6", "yoshida8", "rk4"])
def test_order_of_convergence_against_the_exact_swing(method: str) -> None:
    order = kf.SimplePendulum().method_orders[method]
    theta0, t_end = 1.5, 1.7
    k2 = np.sin(theta0 / 2) ** 2
    exact = 2 * np.arcsin(np.sqrt(k2) * ellipj(ellipk(k2) - np.sqrt(G) * t_end, k2)[0])
    steps = {2: 400, 4: 50, 6: 25, 8: 20}[order]
    errors = [
        abs(kf.integrate(kf.SimplePendulum(), [theta0, 0.0], t_end / n, n, method=method).final[0] - exact)
        for n in (steps, 2 * steps)
    ]
    assert np.log2(errors[0] / errors[1]) == pytest.approx(order, abs=0.4)


def test_without_gravity_the_pendulum_rotates_uniformly() -> None:
    traj = kf.integrate(kf.SimplePendulum(g=0.0), [0.3, 2.0], 0.01, 1000, save_every=100)
    np.testing.assert_allclose(traj.y[:, 0], 0.3 + 2.0 * traj.t, rtol=1e-13)
    np.testing.assert_array_equal(traj.y[:, 1], 2.0)


def test_negative_gravity_swings_about_the_top() -> None:
    # g < 0 turns the pendulum upside down: small swings about θ = π, same period.
    traj = kf.integrate(kf.SimplePendulum(g=-G), [np.pi + 0.01, 0.0], 1e-3, 5000, save_every=1)
    offset = traj.y[:, 0] - np.pi
    assert np.abs(offset).max() == pytest.approx(0.01, rel=1e-6)
    measured = np.diff(zero_crossings(traj.t, offset))
    assert measured == pytest.approx(kf.pendulum_period(1.0, G, 0.01), rel=1e-8)


def test_simple_pendulum_energy_is_the_seeds() -> None:
    p = kf.SimplePendulum(length=1.7, g=3.0, mass=2.5)
    y = np.array([[0.4, -1.2], [3.0, 0.5]])
    want = 0.5 * 2.5 * 1.7**2 * y[:, 1] ** 2 - 2.5 * 3.0 * 1.7 * np.cos(y[:, 0])
    np.testing.assert_allclose(p.energy(y), want, rtol=1e-15)
    assert p.conserved_momentum(y) is None


@pytest.mark.parametrize(
    "call,name",
    [
        (lambda: kf.pendulum_period(1.0, G, np.pi), "amplitude"),
        (lambda: kf.pendulum_period(1.0, G, [0.5, 3.5]), "amplitude"),
        (lambda: kf.pendulum_period(1.0, G, -0.1), "amplitude"),
        (lambda: kf.pendulum_period(1.0, G, np.inf), "amplitude"),
        (lambda: kf.pendulum_period(0.0, G, 0.5), "length"),
        (lambda: kf.pendulum_period(1.0, 0.0, 0.5), "g"),
        (lambda: kf.pendulum_period(1.0, -G, 0.5), "g"),
        (lambda: kf.small_angle_period(-1.0, G), "length"),
        (lambda: kf.small_angle_period(1.0, np.inf), "g"),
        (lambda: kf.conical_pendulum(1.0, G, 0.0), "theta0"),
        (lambda: kf.conical_pendulum(1.0, G, np.pi / 2), "theta0"),
        (lambda: kf.conical_pendulum(1.0, 0.0, 0.5), "g"),
        (lambda: kf.conical_pendulum(0.0, G, 0.5), "length"),
        (lambda: kf.conical_pendulum(1.0, G, 0.5, mass=-1.0), "mass"),
    ],
)
def test_analytic_tools_reject_values_outside_their_domain(call, name: str) -> None:
    with pytest.raises(ValueError, match=name):
        call()


def test_analytic_tools_reject_non_numbers() -> None:
    with pytest.raises(TypeError, match="amplitude"):
        kf.pendulum_period(1.0, G, "wide")


# ---------------------------------------------------------------------------------
# The spherical pendulum

SP = kf.SphericalPendulum(length=1.5, g=G, mass=2.0)


def test_conical_pendulum_numbers_satisfy_the_seed() -> None:
    theta0 = np.array([0.1, 0.6, 1.2])
    c = kf.conical_pendulum(1.5, G, theta0, mass=2.0)
    m, l = 2.0, 1.5
    np.testing.assert_allclose(c.p_phi**2 * np.cos(theta0), m**2 * G * l**3 * np.sin(theta0) ** 4, rtol=1e-14)
    np.testing.assert_allclose(c.phi_dot, c.p_phi / (m * l**2 * np.sin(theta0) ** 2), rtol=1e-14)
    np.testing.assert_allclose(c.period, 2 * np.pi * np.sqrt(l * np.cos(theta0) / G), rtol=1e-15)
    # θ0 is where the effective potential is smallest for that p_φ.
    for th, p in zip(theta0, c.p_phi):
        grid = th + np.linspace(-1e-3, 1e-3, 201)
        assert grid[np.argmin(SP.effective_potential(grid, p))] == pytest.approx(th, abs=1e-5)


@pytest.mark.parametrize("theta0", [0.2, 0.8, 1.3])
def test_conical_motion_stays_on_its_circle_with_the_seeds_period(theta0: float) -> None:
    c = kf.conical_pendulum(SP.length, SP.g, theta0, SP.mass)
    dt = 1e-3
    traj = kf.integrate(SP, [theta0, 0.0, 0.0, c.phi_dot], dt, int(4.3 * c.period / dt), save_every=1)
    assert np.abs(traj.y[:, 0] - theta0).max() < 1e-10
    assert SP.p_phi(traj.y) == pytest.approx(c.p_phi, rel=1e-13)
    # Full turns: the times where the continuous φ passes 2π, 4π, ….
    phi = traj.y[:, 1]
    turns = np.floor(phi / (2 * np.pi))
    i = np.nonzero(np.diff(turns))[0]
    t_turn = traj.t[i] + dt * (2 * np.pi * turns[i + 1] - phi[i]) / (phi[i + 1] - phi[i])
    assert len(t_turn) == 4
    assert np.diff(t_turn) == pytest.approx(c.period, rel=1e-9)


def test_energy_is_kinetic_theta_part_plus_the_effective_potential() -> None:
    y0 = [1.0, 0.5, 0.7, 1.9]
    traj = kf.integrate(SP, y0, 1e-3, 3000, save_every=10)
    th, th_dot = traj.y[..., 0], traj.y[..., 2]
    m, l = SP.mass, SP.length
    decomposed = 0.5 * m * l**2 * th_dot**2 + SP.effective_potential(th, SP.p_phi(y0))
    np.testing.assert_allclose(decomposed, SP.energy(traj.y), rtol=1e-12)
    np.testing.assert_allclose(SP.energy(traj.y), SP.energy(y0), rtol=1e-10)


states = st.tuples(
    st.floats(0.0, np.pi), st.floats(-10.0, 10.0), st.floats(-5.0, 5.0), st.floats(-5.0, 5.0)
)


@given(y0=states, method=st.sampled_from(["leapfrog", "yoshida4", "yoshida8"]))
def test_p_phi_is_conserved_to_round_off(y0: tuple[float, float, float, float], method: str) -> None:
    traj = kf.integrate(SP, y0, 1e-3, 3000, method=method, save_every=100)
    assert traj.status == "ok"
    assert np.all(np.isfinite(traj.y))
    m, l = SP.mass, SP.length
    # The scales of the state: its angular speed (so p_φ ~ m l² speed) and its energy.
    speed = 1.0 + abs(y0[2]) + abs(y0[3])
    p = SP.p_phi(traj.y)
    assert np.abs(p - p[0]).max() <= 1e-13 * m * l**2 * speed
    e = SP.energy(traj.y)
    assert np.abs(e - e[0]).max() <= 1e-3 * m * l * (G + l * speed**2)


@pytest.mark.parametrize("method", ["leapfrog", "yoshida4", "yoshida6", "yoshida8", "rk4"])
@pytest.mark.parametrize("phi0", [0.0, 0.7])
def test_planar_swing_through_the_bottom(method: str, phi0: float) -> None:
    # p_φ = 0: the bob swings through the pole θ = 0, where φ̇ = p_φ/(m l² sin²θ) is 0/0.
    traj = kf.integrate(SP, [1.2, phi0, 0.0, 0.0], 1e-3, 8000, method=method, save_every=1, monitor=True)
    assert traj.status == "ok" and np.all(np.isfinite(traj.y))
    assert np.abs(SP.p_phi(traj.y)).max() < 1e-14
    assert traj.y[:, 0].min() < 1e-3  # it did pass (next to) the bottom
    # In the swing plane: φ is φ0 on one side of the bottom and φ0 ± π on the other.
    side = np.mod(traj.y[:, 1] - phi0 + 0.5, np.pi) - 0.5
    assert np.abs(side).max() < 1e-9
    assert traj.max_energy_error < (1e-5 if method == "leapfrog" else 1e-8)
    # It is the simple pendulum, seen through the signed angle in the swing plane. On
    # the sphere a splitting's drift turns the bob by h θ̇ and its kick adds the
    # tangential gravity: the simple pendulum's own map, so they agree to round-off.
    simple = kf.integrate(kf.SimplePendulum(length=SP.length, g=SP.g), [1.2, 0.0], 1e-3, 8000, method=method, save_every=1)
    tol = 1e-8 if method == "rk4" else 1e-13
    np.testing.assert_allclose(np.cos(traj.y[:, 0]), np.cos(simple.y[:, 0]), rtol=0, atol=tol)


@pytest.mark.parametrize("p_phi", [1e-3, 1e-7, 1e-12, -1e-9])
@pytest.mark.parametrize("method", ["leapfrog", "yoshida4", "yoshida8"])
def test_near_polar_motion_is_regular(p_phi: float, method: str) -> None:
    theta0 = 1.0
    y0 = [theta0, 0.0, 0.0, p_phi / (SP.mass * SP.length**2 * np.sin(theta0) ** 2)]
    traj = kf.integrate(SP, y0, 1e-3, 8000, method=method, save_every=1, monitor=True)
    assert traj.status == "ok" and np.all(np.isfinite(traj.y))
    assert traj.max_energy_error < (1e-5 if method == "leapfrog" else 1e-9)
    assert traj.max_angular_momentum_error < 1e-13
    # φ̇ = p_φ/(m ρ²) never changes sign: φ moves one way only (to round-off), by about
    # π at each of the passes close to the pole.
    steps = np.sign(p_phi) * np.diff(traj.y[:, 1])
    assert steps.min() > -1e-12
    passes = np.count_nonzero(np.diff(np.sign(traj.y[:, 2])) > 0)  # θ̇ turns − → + at the bottom
    assert abs(traj.y[-1, 1]) == pytest.approx(np.pi * passes, abs=0.1)


@pytest.mark.parametrize("method", ["yoshida4", "yoshida8", "kahanli8", "blanesmoan6", "omelyan6", "bcm8p"])
@pytest.mark.parametrize("p_phi", [1e-6, -1e-9])
def test_the_azimuth_keeps_its_branch_through_backward_drifts(method: str, p_phi: float) -> None:
    # These compositions drift backwards in some stages, and near the pole one drift can
    # carry the azimuth across two quadrants (about π): its branch must follow the turn's
    # true direction, p_φ times the drift's sign. The continuous φ then moves by about π
    # per pass, one way, as the leapfrog at a fine step says.
    theta0 = 1.0
    y0 = [theta0, 0.3, 0.0, p_phi / (SP.mass * SP.length**2 * np.sin(theta0) ** 2)]
    traj = kf.integrate(SP, y0, 0.02, 2000, method=method, save_every=1)
    assert traj.status == "ok"
    phi = traj.y[:, 1]
    assert np.abs(np.diff(phi)).max() < np.pi + 0.1
    assert (np.sign(p_phi) * np.diff(phi)).min() > -1e-9
    fine = kf.integrate(SP, y0, 1e-3, 40_000, method="leapfrog").final
    assert phi[-1] == pytest.approx(fine[1], abs=0.2)


@pytest.mark.parametrize("compensated", [True, False])
def test_near_polar_motion_stays_bounded_over_many_swings(compensated: bool) -> None:
    # 200 swings passing ~1e-9 l from the pole: round-off must not accumulate into the
    # energy (a drift that mixed radius errors into the velocity grew them tenfold
    # every few swings, to an O(1) energy error by swing 40).
    y0 = [1.0, 0.0, 0.0, 1e-9]
    traj = kf.integrate(SP, y0, 1e-3, 500_000, monitor=True, compensated=compensated)
    assert traj.max_energy_error < 1e-10
    assert abs(SP.p_phi(traj.final) - SP.p_phi(y0)) < 1e-19


def test_effective_potential_is_the_seeds() -> None:
    th = np.array([0.3, 1.0, 2.5])
    p = np.array([0.0, 0.4, -1.1])
    m, l = SP.mass, SP.length
    want = p**2 / (2 * m * l**2 * np.sin(th) ** 2) - m * G * l * np.cos(th)
    np.testing.assert_allclose(SP.effective_potential(th, p), want, rtol=1e-15)
    # At a pole the bob can only sit with p_φ = 0: the centrifugal barrier is infinite.
    assert SP.effective_potential(0.0, 0.0) == pytest.approx(-m * G * l)
    assert SP.effective_potential(0.0, 0.1) == np.inf


def test_spherical_state_layout_and_momentum_shape() -> None:
    y = np.array([[[0.7, 1.0, 0.2, 0.3]] * 3] * 2)
    assert SP.energy(y).shape == (2, 3)
    assert SP.p_phi(y).shape == (2, 3)
    assert SP.conserved_momentum(y).shape == (2, 3, 1)
    np.testing.assert_allclose(SP.p_phi(y), SP.mass * SP.length**2 * 0.3 * np.sin(0.7) ** 2, rtol=1e-15)
    want_e = 0.5 * SP.mass * SP.length**2 * (0.2**2 + 0.3**2 * np.sin(0.7) ** 2) - SP.mass * G * SP.length * np.cos(0.7)
    np.testing.assert_allclose(SP.energy(y), want_e, rtol=1e-14)
