"""The classic examples of Lagrangian mechanics as immutable parameter objects. Their
quantities are evaluated by the Rust core (the same code the integrators monitor),
vectorised over leading axes."""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _core
from . import _validation as check

FloatArray = NDArray[np.float64]

#: The core's registration of every system (fixed for the life of the process).
_TABLE = _core.system_table()


@functools.lru_cache(maxsize=256)
def _method_table(system: "System") -> tuple[tuple[str, int | None, bool], ...]:
    """The core's methods for a system (name, order, time-transformed), asked once per
    distinct system: systems are immutable and compare by value."""
    return tuple(_core.methods(system.name, system._params()))


@dataclass(frozen=True)
class System:
    """Base of all systems: `dim`, `name`, `energy(y)` and the momentum the engine
    monitors. Subclasses are frozen dataclasses, so they compare by value and pickle.

    What a system is comes from the core's registration of it, read once: its state
    size `dim`, its parameters' domains (checked by the core, with its messages, when a
    system is made), its methods with their orders, and which of them are
    time-transformed."""

    name: ClassVar[str]
    dim: ClassVar[int]
    #: The quantities the flow conserves, by name (e.g. "energy", "angular_momentum").
    conserved: ClassVar[tuple[str, ...]]
    #: Whether the system has a singular centre (r = 0) that orbits can fall onto.
    has_centre: ClassVar[bool]

    def __init_subclass__(cls, **kwargs: object) -> None:
        super().__init_subclass__(**kwargs)
        if cls.name not in _TABLE:
            raise TypeError(
                f"{cls.__name__}: the core registers no system {cls.name!r}; it has {', '.join(sorted(_TABLE))}"
            )
        facts = _TABLE[cls.name]
        cls.dim = facts["dim"]
        cls.conserved = tuple(facts["conserved"])
        cls.has_centre = facts["centre"]

    def __post_init__(self) -> None:
        # Python checks only that each value is a number (TypeError); the domains, and
        # the messages that name them, are the core's.
        for name, optional in self._parameter_names():
            value = getattr(self, name)
            if not (optional and value is None):
                object.__setattr__(self, name, check.real(name, value))
        _core.check_params(self.name, self._params())


    @classmethod
    def _parameter_names(cls) -> list[tuple[str, bool]]:
        return [(p["name"], p["optional"]) for p in _TABLE[cls.name]["params"]]

    @classmethod
    def parameter_domains(cls) -> dict[str, tuple[str, bool]]:
        """Each constructor parameter's domain, as the core checks it: name →
        (`"positive"`, `"non_negative"` or `"finite"`, whether it may be None)."""
        return {p["name"]: (p["domain"], p["optional"]) for p in _TABLE[cls.name]["params"]}

    def _params(self) -> list[tuple[str, float | None]]:
        """The numbers the Rust core builds the system from (None: an optional one left out)."""
        return [(name, getattr(self, name)) for name, _ in self._parameter_names()]

    def _invariants(self, y: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Energy `(...)`, angular momentum `(..., 3)` and energy budget `(...)`."""
        arr = check.float_array("y", y)
        if arr.ndim == 0 or arr.shape[-1] != self.dim:
            raise ValueError(f"y: expected shape (..., {self.dim}), got {arr.shape}")
        batch = arr.shape[:-1]
        flat = np.ascontiguousarray(arr.reshape(-1, self.dim))
        e, h, budget = _core.invariants(self.name, self._params(), flat)
        return e.reshape(batch), h.reshape(batch + (3,)), budget.reshape(batch)

    def energy(self, y: ArrayLike) -> FloatArray:
        """The conserved energy of each state `(..., dim)`, shape `(...)`."""
        return self._invariants(y)[0]

    def conserved_momentum(self, y: ArrayLike) -> FloatArray | None:
        """The conserved momentum the engine monitors, `(..., k)`, or None when the
        system has none. `angular_momentum_error` compares its norm."""
        return None

    @property
    def methods(self) -> list[str]:
        """The integration methods this system supports, in the order users see them."""
        return [name for name, _, _ in _method_table(self)]

    @property
    def method_orders(self) -> dict[str, int | None]:
        """Each method's order of accuracy in `dt` (the global error of a fixed span
        shrinks like dt**order), as the core's coefficient tables give it; None for a
        method exact for this system (`"kepler"`, the exact Kepler drift). For a
        time-transformed method the order is in its own (transformed) step, and for the
        Wisdom–Holman family in the perturbation's step."""
        return {name: order for name, order, _ in _method_table(self)}

    @property
    def time_transformed_methods(self) -> frozenset[str]:
        """The methods whose `dt` is a step in a transformed time: the physical time t is
        then one more value of the engine's state, and `Trajectory.t` has the batch shape."""
        return frozenset(name for name, _, transformed in _method_table(self) if transformed)


@dataclass(frozen=True)
class Kepler(System):
    """The relative coordinate of the two-body problem, r = r1 − r2, per unit reduced
    mass: H = ½|v|² − GM/|r|. State `[x, y, z, vx, vy, vz]`; `gm` = G(m1 + m2).

    `c`: the speed of light, for the leading relativistic correction: the effective
    potential gains −GM h²/(c² r³), h the orbit's angular momentum from its initial
    state, so a = −GM r/r³ (1 + 3h²/(c² r²)). None is Newtonian.

    `collision_radius`: an orbit whose separation falls to it (or to zero) stops with
    status "collision".
    """

    gm: float = 1.0
    c: float | None = None
    collision_radius: float = 0.0

    name: ClassVar[str] = "Kepler"

    def angular_momentum(self, y: ArrayLike) -> FloatArray:
        """h = r × v, shape `(..., 3)`."""
        return self._invariants(y)[1]

    def conserved_momentum(self, y: ArrayLike) -> FloatArray:
        return self.angular_momentum(y)


def _states_of(name: str, y: ArrayLike, dim: int) -> FloatArray:
    """States `(..., dim)` as float64; NaN rows (orbits that stopped) pass through."""
    arr = check.float_array(name, y)
    if arr.ndim == 0 or arr.shape[-1] != dim:
        raise ValueError(f"{name}: expected shape (..., {dim}), got {arr.shape}")
    return arr


@dataclass(frozen=True)
class SimplePendulum(System):
    """A bob of mass m on a rigid rod of length l swinging in a plane:
    L = ½ m l² θ̇² + m g l cos θ, θ from the downward vertical. State `[theta, theta_dot]`.
    `g` may be zero (a free rotor) or negative (gravity pointing up)."""

    length: float = 1.0
    g: float = 9.81
    mass: float = 1.0

    name: ClassVar[str] = "SimplePendulum"


@dataclass(frozen=True)
class SphericalPendulum(System):
    """A bob on a rod of length l free to move on its sphere:
    L = ½ m l² (θ̇² + φ̇² sin²θ) + m g l cos θ, θ from the downward vertical
    (z = −l cos θ). State `[theta, phi, theta_dot, phi_dot]`; φ is continuous (it
    accumulates over revolutions) and jumps by π where the bob passes the pole.

    The engine integrates on the sphere in Cartesian coordinates, so planar swings
    through the bottom and near-polar motion are regular."""

    length: float = 1.0
    g: float = 9.81
    mass: float = 1.0

    name: ClassVar[str] = "SphericalPendulum"

    def p_phi(self, y: ArrayLike) -> FloatArray:
        """p_φ = m l² φ̇ sin²θ, the z angular momentum, shape `(...)`."""
        return self._invariants(y)[1][..., 2]

    def effective_potential(self, theta: ArrayLike, p_phi: ArrayLike) -> FloatArray:
        """V_eff(θ) = p_φ²/(2 m l² sin²θ) − m g l cos θ (inf at the poles when p_φ ≠ 0)."""
        th = check.float_array("theta", theta)
        p = check.float_array("p_phi", p_phi)
        m, l = self.mass, self.length
        with np.errstate(divide="ignore", invalid="ignore"):
            centrifugal = np.where(p == 0.0, 0.0, p**2 / (2.0 * m * l**2 * np.sin(th) ** 2))
        return centrifugal - m * self.g * l * np.cos(th)

    def conserved_momentum(self, y: ArrayLike) -> FloatArray:
        return self.p_phi(y)[..., None]


@dataclass(frozen=True)
class RadialKepler(System):
    """The Kepler problem in its orbital plane, in polar coordinates, per unit reduced
    mass: L = ½ (ṙ² + r² φ̇²) + GM/r. State `[r, phi, r_dot, phi_dot]`; h = r² φ̇ is
    conserved. `c` adds the relativistic term −GM h²/(c² r³) to the effective potential."""

    gm: float = 1.0
    c: float | None = None

    name: ClassVar[str] = "RadialKepler"

    def angular_momentum(self, y: ArrayLike) -> FloatArray:
        """h = r² φ̇, shape `(...)`."""
        return self._invariants(y)[1][..., 2]

    def effective_potential(self, r: ArrayLike, h: ArrayLike) -> FloatArray:
        """V_eff(r) = h²/(2r²) − GM/r − GM h²/(c² r³) (the last term only with `c`)."""
        rr = check.float_array("r", r)
        h2 = check.float_array("h", h) ** 2
        inv_c2 = 0.0 if self.c is None else 1.0 / self.c**2
        with np.errstate(divide="ignore", invalid="ignore"):
            return h2 / (2.0 * rr**2) - self.gm / rr - self.gm * h2 * inv_c2 / rr**3

    def conserved_momentum(self, y: ArrayLike) -> FloatArray:
        return self.angular_momentum(y)[..., None]


@dataclass(frozen=True)
class TwoBody(System):
    """Two point masses under their mutual gravity, in an inertial frame:
    L = ½ m1 |ṙ1|² + ½ m2 |ṙ2|² + G m1 m2 / |r1 − r2|.
    State `[x1, y1, z1, x2, y2, z2, vx1, vy1, vz1, vx2, vy2, vz2]`.

    `collision_radius`: a pair whose separation falls to it (or to zero) stops with
    status "collision"; `reduced()` keeps it.
    """

    m1: float
    m2: float
    G: float = 1.0
    collision_radius: float = 0.0

    name: ClassVar[str] = "TwoBody"

    @property
    def total_mass(self) -> float:
        """M = m1 + m2."""
        return self.m1 + self.m2

    @property
    def reduced_mass(self) -> float:
        """μ = m1 m2 / M."""
        return self.m1 * self.m2 / self.total_mass

    def reduced(self) -> Kepler:
        """The equivalent one-body problem of r = r1 − r2: Kepler(gm = G M)."""
        return Kepler(gm=self.G * self.total_mass, collision_radius=self.collision_radius)

    def momentum(self, y: ArrayLike) -> FloatArray:
        """The total momentum m1 v1 + m2 v2, shape `(..., 3)`."""
        s = _states_of("y", y, self.dim)
        return self.m1 * s[..., 6:9] + self.m2 * s[..., 9:12]

    def angular_momentum(self, y: ArrayLike) -> FloatArray:
        """The total angular momentum m1 r1 × v1 + m2 r2 × v2, shape `(..., 3)`."""
        return self._invariants(y)[1]

    def conserved_momentum(self, y: ArrayLike) -> FloatArray:
        return self.angular_momentum(y)

    def to_relative(self, y: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """(R, V, r, v): centre of mass, its velocity, and r = r1 − r2, v = v1 − v2,
        each `(..., 3)`."""
        s = _states_of("y", y, self.dim)
        M = self.total_mass
        R = (self.m1 * s[..., 0:3] + self.m2 * s[..., 3:6]) / M
        V = (self.m1 * s[..., 6:9] + self.m2 * s[..., 9:12]) / M
        return R, V, s[..., 0:3] - s[..., 3:6], s[..., 6:9] - s[..., 9:12]

    def from_relative(self, R: ArrayLike, V: ArrayLike, r: ArrayLike, v: ArrayLike) -> FloatArray:
        """States `(..., 12)` from centre of mass and relative coordinates (each
        `(..., 3)`, broadcast together): r1 = R + (m2/M) r, r2 = R − (m1/M) r."""
        parts = [_states_of(name, a, 3) for name, a in (("R", R), ("V", V), ("r", r), ("v", v))]
        R_, V_, r_, v_ = np.broadcast_arrays(*parts)
        f1, f2 = self.m2 / self.total_mass, self.m1 / self.total_mass
        return np.concatenate([R_ + f1 * r_, R_ - f2 * r_, V_ + f1 * v_, V_ - f2 * v_], axis=-1)
