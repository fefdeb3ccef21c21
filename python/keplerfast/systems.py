"""The seed's systems as immutable parameter objects. Their quantities are evaluated by
the Rust core (the same code the integrators monitor), vectorised over leading axes."""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _core
from . import _validation as check

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class System:
    """Base of all systems: `dim`, `name`, `energy(y)` and the momentum the engine
    monitors. Subclasses are frozen dataclasses, so they compare by value and pickle."""

    name: ClassVar[str]
    dim: ClassVar[int]

    def _params(self) -> list[tuple[str, float]]:
        """The numbers the Rust core builds the system from."""
        return [(f.name, float(getattr(self, f.name))) for f in fields(self) if getattr(self, f.name) is not None]

    @property
    def _core_system(self) -> str:
        """The core's name for this system."""
        return self.name

    def _invariants(self, y: ArrayLike) -> tuple[FloatArray, FloatArray]:
        arr = check.float_array("y", y)
        if arr.ndim == 0 or arr.shape[-1] != self.dim:
            raise ValueError(f"y: expected shape (..., {self.dim}), got {arr.shape}")
        batch = arr.shape[:-1]
        flat = np.ascontiguousarray(arr.reshape(-1, self.dim))
        e, h = _core.invariants(self._core_system, self._params(), flat)
        return e.reshape(batch), h.reshape(batch + (3,))

    def energy(self, y: ArrayLike) -> FloatArray:
        """The conserved energy of each state `(..., dim)`, shape `(...)`."""
        return self._invariants(y)[0]

    def conserved_momentum(self, y: ArrayLike) -> FloatArray | None:
        """The conserved momentum the engine monitors, `(..., k)`, or None when the
        system has none. `angular_momentum_error` compares its norm."""
        return None

    @property
    def methods(self) -> list[str]:
        """The integration methods this system supports."""
        return list(_core.methods(self._core_system, self._params()))


@dataclass(frozen=True)
class Kepler(System):
    """The relative coordinate of the two-body problem, r = r1 − r2, per unit reduced
    mass: H = ½|v|² − GM/|r|. State `[x, y, z, vx, vy, vz]`; `gm` = G(m1 + m2).

    `collision_radius`: an orbit whose separation falls to it (or to zero) stops with
    status "collision".
    """

    gm: float = 1.0
    c: float | None = None
    collision_radius: float = 0.0

    name: ClassVar[str] = "Kepler"
    dim: ClassVar[int] = 6

    def __post_init__(self) -> None:
        object.__setattr__(self, "gm", check.positive("gm", self.gm))
        if self.c is not None:
            object.__setattr__(self, "c", check.positive("c", self.c))
        object.__setattr__(self, "collision_radius", check.non_negative("collision_radius", self.collision_radius))

    @property
    def _core_system(self) -> str:
        return self.name if self.c is None else "KeplerRelativistic"

    def angular_momentum(self, y: ArrayLike) -> FloatArray:
        """h = r × v, shape `(..., 3)`."""
        return self._invariants(y)[1]

    def conserved_momentum(self, y: ArrayLike) -> FloatArray:
        return self.angular_momentum(y)

