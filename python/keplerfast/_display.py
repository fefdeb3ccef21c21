"""How each system is shown to a person, one entry per system: its name in words, the
components of its state, and the relative Kepler coordinates of the Kepler family. The
command line (help, messages) and the plots read this table instead of testing types; a
new system adds its row here."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
from numpy.typing import NDArray

from .analytic import elements, state_from_elements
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
    #: The state of orbital elements (a, e, i, Ω, ω, ν), for systems that take them.
    from_elements: Callable[[System, FloatArray], FloatArray] | None = None

    def time_unit(self, system: System, y0: FloatArray) -> tuple[float, str]:
        """The natural time unit of a run from `y0` and its name: the orbit's period P
        (Kepler family, bound), the small-swing period T₀ = 2π√(l/g) (pendulums, g > 0)."""
        if self.relative is not None:
            kepler, rel = self.relative(system, y0[None])
            scales = kepler_scales(kepler, rel[0])
            return scales.time, scales.time_name
        g, length = float(getattr(system, "g", 0.0)), float(getattr(system, "length", 0.0))
        if g > 0 and length > 0:
            return float(2 * np.pi * np.sqrt(length / g)), "T₀"
        return 1.0, "(time unit of the parameters)"


@dataclass(frozen=True)
class Scales:
    """Units a Kepler orbit is drawn in: a and P when bound, r_p and (r_p³/GM)^½ when not."""

    length: float
    length_name: str
    time: float
    time_name: str


def kepler_scales(kepler: Kepler, y0: FloatArray) -> Scales:
    el = elements(kepler.gm, y0)
    a = float(el.a)
    if np.isfinite(a) and a > 0:
        return Scales(a, "a", float(2 * np.pi * np.sqrt(a**3 / kepler.gm)), "P")
    r = float(el.r_peri) if float(el.r_peri) > 0 else float(np.linalg.norm(y0[:3]))
    return Scales(r, "r_p", float(np.sqrt(r**3 / kepler.gm)), "(r_p³/GM)^½")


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


def _kepler_elements(system: System, values: FloatArray) -> FloatArray:
    return state_from_elements(system.gm, *values)  # type: ignore[attr-defined]


VIEWS: dict[str, View] = {
    "SimplePendulum": View("simple pendulum", ("θ", "θ̇")),
    "SphericalPendulum": View("spherical pendulum", ("θ", "φ", "θ̇", "φ̇")),
    "RadialKepler": View("Kepler problem in polar form", ("r", "φ", "ṙ", "φ̇"), _radial),
    "Kepler": View("Kepler problem", ("x", "y", "z", "vx", "vy", "vz"), _kepler, _kepler_elements),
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
