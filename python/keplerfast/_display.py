"""How each system is shown to a person, one entry per system: its name in words, the
components of its state, and the relative Kepler coordinates of the Kepler family. The
command line (help, messages) and the plots read this table instead of testing types; a
new system adds its row here."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
from numpy.typing import NDArray

from .systems import Kepler, System

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class View:
    #: The system in words, as a title says it ("Kepler problem").
    title: str
    #: The components of its public state, in order.
    state: tuple[str, ...]
    #: For the Kepler family: the equivalent `Kepler` and the relative Cartesian states
    #: `(n, 6)` of states `(n, dim)`; None for systems without a Kepler orbit.
    relative: Callable[[System, FloatArray], tuple[Kepler, FloatArray]] | None = None


def _kepler(system: System, s: FloatArray) -> tuple[Kepler, FloatArray]:
    assert isinstance(system, Kepler)
    return system, s


def _two_body(system: System, s: FloatArray) -> tuple[Kepler, FloatArray]:
    _, _, r, v = system.to_relative(s)  # type: ignore[attr-defined]
    return system.reduced(), np.concatenate([r, v], axis=-1)  # type: ignore[attr-defined]


def _radial(system: System, s: FloatArray) -> tuple[Kepler, FloatArray]:
    r, phi, r_dot, phi_dot = s.T
    c, si = np.cos(phi), np.sin(phi)
    zero = np.zeros_like(r)
    cart = np.stack([r * c, r * si, zero, r_dot * c - r * phi_dot * si, r_dot * si + r * phi_dot * c, zero], axis=-1)
    return Kepler(gm=system.gm, c=system.c), cart  # type: ignore[attr-defined]


VIEWS: dict[str, View] = {
    "SimplePendulum": View("simple pendulum", ("θ", "θ̇")),
    "SphericalPendulum": View("spherical pendulum", ("θ", "φ", "θ̇", "φ̇")),
    "RadialKepler": View("Kepler problem in polar form", ("r", "φ", "ṙ", "φ̇"), _radial),
    "Kepler": View("Kepler problem", ("x", "y", "z", "vx", "vy", "vz"), _kepler),
    "TwoBody": View("two-body problem", ("x1", "y1", "z1", "x2", "y2", "z2",
                                          "vx1", "vy1", "vz1", "vx2", "vy2", "vz2"), _two_body),
}


def view(system: System | type[System]) -> View:
    """The row of `system` (an instance or a class); a system without one is shown by
    its class name and numbered components."""
    found = VIEWS.get(system.name)
    if found is not None:
        return found
    return View(system.name, tuple(f"y[{i}]" for i in range(system.dim)))
