"""Every system with every method: parameters checked, quantities as Lagrangian mechanics writes
them, orders of convergence against exact or tightly converged references, bounded
energy errors for the symplectic methods, and batches equal to lone runs bit for bit."""

from __future__ import annotations

import dataclasses
import typing

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import keplerfast as kf
from _reliability import systems
from conftest import kepler_state

G = 9.81
METHODS = ["leapfrog", "yoshida4", "yoshida6", "yoshida8", "rk4"]
SYMPLECTIC = METHODS[:-1]

SPHERICAL = kf.SphericalPendulum(length=1.2, g=G, mass=0.8)
RELATIVISTIC = kf.Kepler(gm=1.0, c=8.0)
TWO_BODY = kf.TwoBody(m1=2.0, m2=0.5, G=1.5)


def two_body_state() -> np.ndarray:
    rel = kepler_state(gm=TWO_BODY.G * TWO_BODY.total_mass, a=1.0, e=0.3, inclination=0.4)
    return TWO_BODY.from_relative([0.1, 0.2, -0.3], [0.01, -0.02, 0.03], rel[:3], rel[3:])


# A typical state of each system, the step its methods are run at, and its time scale.
CASES = {
    "SimplePendulum": (kf.SimplePendulum(length=0.7, g=G, mass=1.3), np.array([2.0, 0.5]), 1e-3),
    "SphericalPendulum": (SPHERICAL, np.array([1.1, 0.3, 0.4, 2.0]), 1e-3),
    "RadialKepler": (kf.RadialKepler(gm=1.0), np.array([0.8, 0.0, 0.2, 1.6]), 2e-3),
    "RadialKeplerRelativistic": (kf.RadialKepler(gm=1.0, c=8.0), np.array([0.8, 0.0, 0.2, 1.6]), 2e-3),
    "KeplerRelativistic": (RELATIVISTIC, kepler_state(a=1.0, e=0.4, inclination=0.3), 2e-3),
    "TwoBody": (TWO_BODY, two_body_state(), 2e-3),
}


@pytest.mark.parametrize("case", CASES)
def test_every_system_offers_every_method(case: str) -> None:
    system, _, _ = CASES[case]
    assert set(METHODS) <= set(system.methods)


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("case", CASES)
def test_every_method_runs_every_system(case: str, method: str) -> None:
    system, y0, dt = CASES[case]
    traj = kf.integrate(system, y0, dt, 20_000, method=method, save_every=100, monitor=True)
    assert traj.status == "ok"
    assert traj.y.shape == (201, system.dim)
    assert np.all(np.isfinite(traj.y))
    de = np.abs(traj.energy_error())
    if method == "rk4":
        assert de.max() < 1e-5
        return
    # Symplectic: the error oscillates without growing; the second half's peak is no
    # larger than the first's beyond the oscillation's own spread.
    assert traj.max_energy_error < (1e-4 if method == "leapfrog" else 1e-8)
    assert de[101:].max() < 1.5 * de[:101].max() + 1e-13


def test_rk4_energy_error_grows_where_the_splittings_do_not() -> None:
    system, y0, dt = CASES["SphericalPendulum"]
    errs = {
        m: np.abs(kf.integrate(system, y0, 4 * dt, 50_000, method=m, save_every=1000).energy_error())
        for m in ("yoshida4", "rk4")
    }
    assert errs["rk4"][-1] > 10 * errs["rk4"][5]  # secular drift
    assert errs["yoshida4"][-10:].max() < 2 * errs["yoshida4"][:10].max() + 1e-14


# --- orders of convergence -------------------------------------------------------


def spherical_reference(y0: np.ndarray, t: float) -> np.ndarray:
    """The Euler–Lagrange equations in (θ, φ), away from the poles, by DOP853 at tight tolerance."""
    m, l, g = SPHERICAL.mass, SPHERICAL.length, SPHERICAL.g
    p_phi = m * l**2 * y0[3] * np.sin(y0[0]) ** 2

    def rhs(_t: float, s: np.ndarray) -> list[float]:
        th, _, th_dot = s
        phi_dot = p_phi / (m * l**2 * np.sin(th) ** 2)
        return [th_dot, phi_dot, -g / l * np.sin(th) + phi_dot**2 * np.sin(th) * np.cos(th)]

    th, phi, th_dot = solve_ivp(rhs, (0, t), y0[:3], method="DOP853", rtol=3e-14, atol=1e-14).y[:, -1]
    return np.array([th, phi, th_dot, p_phi / (m * l**2 * np.sin(th) ** 2)])


def cartesian_reference(accel, y0: np.ndarray, t: float) -> np.ndarray:
    def rhs(_t: float, s: np.ndarray) -> np.ndarray:
        return np.concatenate([s[3:], accel(s[:3])])

    return solve_ivp(rhs, (0, t), y0, method="DOP853", rtol=3e-14, atol=1e-14).y[:, -1]


def relativistic_reference(y0: np.ndarray, t: float) -> np.ndarray:
    gm, c = RELATIVISTIC.gm, RELATIVISTIC.c
    h2 = np.sum(np.cross(y0[:3], y0[3:]) ** 2)
    return cartesian_reference(lambda r: -gm * r / np.linalg.norm(r) ** 3 * (1 + 3 * h2 / (c**2 * r @ r)), y0, t)


def radial_reference(y0: np.ndarray, t: float) -> np.ndarray:
    r, phi, r_dot, phi_dot = y0
    cart = [r * np.cos(phi), r * np.sin(phi), 0.0, r_dot * np.cos(phi) - r * phi_dot * np.sin(phi), r_dot * np.sin(phi) + r * phi_dot * np.cos(phi), 0.0]
    x, y, _, vx, vy, _ = kf.propagate_kepler(1.0, cart, t)
    rr = np.hypot(x, y)
    return np.array([rr, np.arctan2(y, x), (x * vx + y * vy) / rr, (x * vy - y * vx) / rr**2])


def two_body_reference(y0: np.ndarray, t: float) -> np.ndarray:
    R, V, r, v = TWO_BODY.to_relative(y0)
    rel = kf.propagate_kepler(TWO_BODY.reduced().gm, np.concatenate([r, v]), t)
    return TWO_BODY.from_relative(R + V * t, V, rel[:3], rel[3:])


# (case, reference, time span, steps of the coarser run for orders 2, 4, 6, 8)
ORDER_CASES = [
    ("SphericalPendulum", spherical_reference, 1.5, {2: 400, 4: 60, 6: 30, 8: 20}),
    ("RadialKepler", radial_reference, 3.0, {2: 400, 4: 60, 6: 30, 8: 20}),
    ("KeplerRelativistic", relativistic_reference, 3.0, {2: 400, 4: 100, 6: 40, 8: 40}),
    ("TwoBody", two_body_reference, 3.0, {2: 1000, 4: 200, 6: 80, 8: 80}),
]


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("case,reference,t_end,steps", ORDER_CASES, ids=[c[0] for c in ORDER_CASES])
def test_order_of_convergence(case: str, reference, t_end: float, steps: dict[int, int], method: str) -> None:
    system, y0, _ = CASES[case]
    order = system.method_orders[method]
    exact = reference(y0, t_end)
    n = steps[order]
    errors = [np.abs(kf.integrate(system, y0, t_end / k, k, method=method).final - exact).max() for k in (n, 2 * n)]
    assert errors[1] > 1e-11, "the finer run is at the reference's accuracy: coarsen the steps"
    assert np.log2(errors[0] / errors[1]) == pytest.approx(order, abs=0.4)


# --- batches ---------------------------------------------------------------------


@pytest.mark.parametrize("method", ["yoshida4", "rk4"])
@pytest.mark.parametrize("case", CASES)
def test_batch_equals_solo_bit_for_bit(case: str, method: str) -> None:
    system, y0, dt = CASES[case]
    rng = np.random.default_rng(7)
    batch = y0 * (1 + 0.05 * rng.standard_normal((37, system.dim)))  # a full block and a partial one
    together = kf.integrate(system, batch, dt, 300, method=method).final
    for i in (0, 20, 31, 32, 36):
        np.testing.assert_array_equal(together[i], kf.integrate(system, batch[i], dt, 300, method=method).final)


# --- the quantities, as the Lagrangians give them -------------------------------------


def test_radial_kepler_quantities() -> None:
    rk = kf.RadialKepler(gm=2.0, c=5.0)
    y = np.array([[1.5, 0.3, -0.2, 0.7], [0.9, 2.0, 0.4, 1.1]])
    r, r_dot, h = y[:, 0], y[:, 2], y[:, 0] ** 2 * y[:, 3]
    np.testing.assert_allclose(rk.angular_momentum(y), h, rtol=1e-15)
    np.testing.assert_allclose(rk.conserved_momentum(y), h[:, None], rtol=1e-15)
    veff = h**2 / (2 * r**2) - 2.0 / r - 2.0 * h**2 / (25.0 * r**3)
    np.testing.assert_allclose(rk.effective_potential(r, h), veff, rtol=1e-15)
    np.testing.assert_allclose(rk.energy(y), 0.5 * r_dot**2 + veff, rtol=1e-14)
    newtonian = kf.RadialKepler(gm=2.0)
    np.testing.assert_allclose(newtonian.energy(y), 0.5 * r_dot**2 + h**2 / (2 * r**2) - 2.0 / r, rtol=1e-14)


def test_radial_infall_is_a_collision() -> None:
    traj = kf.integrate(kf.RadialKepler(), np.array([[1.0, 0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 1.0]]), 1e-3, 5000)
    assert list(traj.status) == ["collision", "ok"]
    # From rest at r = 1 the fall to r = 0 takes π/(2√2) for GM = 1.
    assert traj.stop_step[0] * 1e-3 == pytest.approx(np.pi / (2 * np.sqrt(2)), abs=2e-2)


@pytest.mark.parametrize("case", CASES)
def test_angular_momentum_error_works_where_a_momentum_is_conserved(case: str) -> None:
    system, y0, dt = CASES[case]
    traj = kf.integrate(system, y0, dt, 1000, save_every=100, method="yoshida4")
    if isinstance(system, kf.SimplePendulum):
        assert system.conserved_momentum(y0) is None
        with pytest.raises(ValueError, match="angular momentum"):
            traj.angular_momentum_error()
    else:
        err = traj.angular_momentum_error()
        assert err.shape == (11,)
        assert np.all(err < 1e-13)


def test_quantities_are_vectorised_over_leading_axes() -> None:
    for system, y0, _ in CASES.values():
        y = np.broadcast_to(y0, (2, 3, system.dim))
        assert system.energy(y).shape == (2, 3)
        np.testing.assert_array_equal(system.energy(y), system.energy(y0))
        momentum = system.conserved_momentum(y)
        if momentum is not None:
            assert momentum.shape[:2] == (2, 3)


def test_names_dimensions_and_immutability() -> None:
    dims = {kf.SimplePendulum: 2, kf.SphericalPendulum: 4, kf.RadialKepler: 4, kf.TwoBody: 12}
    for cls, dim in dims.items():
        system = cls(1.0, 1.0) if cls is kf.TwoBody else cls()
        assert system.dim == dim and system.name == cls.__name__
        with pytest.raises(dataclasses.FrozenInstanceError):
            system.mass = 2.0  # type: ignore[misc]
    assert kf.SimplePendulum().g == 9.81 and kf.SphericalPendulum().length == 1.0
    assert kf.RadialKepler().c is None and kf.TwoBody(1.0, 2.0).G == 1.0


# --- parameters and inputs -------------------------------------------------------

BAD_PARAMETERS = [
    (kf.SimplePendulum, {"length": 0.0}, "length"),
    (kf.SimplePendulum, {"length": -1.0}, "length"),
    (kf.SimplePendulum, {"length": np.inf}, "length"),
    (kf.SimplePendulum, {"g": np.nan}, "g"),
    (kf.SimplePendulum, {"g": -np.inf}, "g"),
    (kf.SimplePendulum, {"mass": 0.0}, "mass"),
    (kf.SimplePendulum, {"mass": np.nan}, "mass"),
    (kf.SphericalPendulum, {"length": -2.0}, "length"),
    (kf.SphericalPendulum, {"g": np.inf}, "g"),
    (kf.SphericalPendulum, {"mass": -1.0}, "mass"),
    (kf.RadialKepler, {"gm": 0.0}, "gm"),
    (kf.RadialKepler, {"gm": np.nan}, "gm"),
    (kf.RadialKepler, {"c": 0.0}, "c"),
    (kf.RadialKepler, {"c": -3.0}, "c"),
    (kf.RadialKepler, {"c": np.inf}, "c"),
    (kf.Kepler, {"c": 0.0}, "c"),
    (kf.Kepler, {"c": np.nan}, "c"),
]


@pytest.mark.parametrize("cls,kwargs,name", BAD_PARAMETERS)
def test_bad_parameters_are_refused(cls, kwargs: dict[str, float], name: str) -> None:
    with pytest.raises(ValueError, match=f"^{name}:"):
        cls(**kwargs)


@pytest.mark.parametrize("cls,name", [(kf.SimplePendulum, "length"), (kf.SphericalPendulum, "g"), (kf.RadialKepler, "c")])
def test_non_numbers_are_refused(cls, name: str) -> None:
    with pytest.raises(TypeError, match=name):
        cls(**{name: "1.0"})


def test_gravity_may_be_zero_or_negative() -> None:
    for g in (0.0, -3.0):
        assert kf.SimplePendulum(g=g).g == g
        assert kf.SphericalPendulum(g=g).g == g


@pytest.mark.parametrize(
    "system,params,name",
    [
        ("SimplePendulum", [("length", -1.0), ("g", 1.0), ("mass", 1.0)], "length"),
        ("SphericalPendulum", [("length", 1.0), ("g", np.nan), ("mass", 1.0)], "g"),
        ("RadialKepler", [("gm", 1.0), ("c", 0.0)], "c"),
        ("Kepler", [("gm", 1.0), ("c", 0.0), ("collision_radius", 0.0)], "c"),
        ("TwoBody", [("m1", 1.0), ("m2", 1.0), ("G", -1.0), ("collision_radius", 0.0)], "G"),
    ],
)
def test_the_core_checks_parameters_again(system: str, params, name: str) -> None:
    # The Python classes validate first; the core never trusts its caller.
    with pytest.raises(ValueError, match=f"^{name}:"):
        kf._core.methods(system, params)


@pytest.mark.parametrize("case", CASES)
def test_bad_states_are_refused(case: str) -> None:
    system, y0, dt = CASES[case]
    with pytest.raises(ValueError, match="y0"):
        kf.integrate(system, y0[:-1], dt, 10)
    bad = y0.copy()
    bad[0] = np.nan
    with pytest.raises(ValueError, match="y0"):
        kf.integrate(system, bad, dt, 10)
    with pytest.raises(ValueError, match="y"):
        system.energy(np.zeros(system.dim + 1))


# --- the facts come from the core's registration -------------------------------------


@pytest.mark.parametrize("case", systems(), ids=lambda c: c.id)
def test_every_parameter_has_one_domain_the_tests_know(case) -> None:
    """The reliability tests sort parameters by the domains the core reports; a domain
    they do not know would leave a parameter untested."""
    domains = case.cls.parameter_domains()
    init_fields = [f.name for f in dataclasses.fields(case.cls) if f.init]
    assert list(domains) == init_fields
    sorted_ = case.positive + case.finite + case.non_negative + case.optional_positive
    assert sorted(sorted_) == sorted(domains)


@pytest.mark.parametrize("case", systems(), ids=lambda c: c.id)
def test_method_facts_agree_with_each_other(case) -> None:
    system = case.make()
    orders = system.method_orders
    assert list(orders) == system.methods
    assert system.time_transformed_methods <= set(orders)
    assert all(order is None or (isinstance(order, int) and order >= 2) for order in orders.values())
    # A time-transformed method keeps one more value per state: the physical time.
    for method in system.methods:
        sim = kf.Simulation(system, np.array(case.state), 1e-3, method)
        assert sim._engine_dim == system.dim + (method in system.time_transformed_methods)


def test_a_system_the_core_does_not_register_is_refused_at_class_creation() -> None:
    with pytest.raises(TypeError, match="registers no system 'Tetrahedron'"):

        @dataclasses.dataclass(frozen=True)
        class Tetrahedron(kf.System):
            name: typing.ClassVar[str] = "Tetrahedron"
