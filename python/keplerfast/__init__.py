"""keplerfast: symplectic integration of the simple and spherical pendulum and the
gravitational two-body (Kepler) problem, with a Rust core that runs big batches of
independent orbits on all cores.

    >>> import keplerfast as kf
    >>> traj = kf.integrate(kf.Kepler(), [1, 0, 0, 0, 1.2, 0], dt=1e-3, steps=10_000)
"""

from __future__ import annotations

import os

from importlib.metadata import PackageNotFoundError, version

from . import _core
from .analytic import Elements, elements, kepler_period, orbit_radius, areal_velocity, propagate_kepler
from .analytic import state_from_elements
from .checkpoint import CheckpointBusyError, CheckpointError, resume
from .events import Event, Events
from .simulation import EnergyDriftWarning, Simulation, Trajectory, integrate
from .analytic import ConicalPendulum, conical_pendulum, pendulum_period, small_angle_period
from .systems import Kepler, System
from .systems import RadialKepler, SimplePendulum, SphericalPendulum, TwoBody

try:
    __version__ = version("keplerfast")
except PackageNotFoundError:  # running from a source tree
    __version__ = "0+unknown"

simd_level = _core.simd_level


def open(path: "str | os.PathLike[str]") -> Trajectory:  # noqa: A001 (the public name)
    """The Trajectory of the Zarr store at `path`, written by `integrate(..., out=path)`
    (its `y` reads from disk as it is sliced). Needs the `zarr` extra."""
    from .store import open as open_store

    return open_store(path)

#: Submodules with optional dependencies, imported on first use (`kf.plot.orbit(...)`).
_LAZY_SUBMODULES = ("cli", "dask", "demo", "plot", "runfile", "store")


def __getattr__(name: str) -> object:
    if name in _LAZY_SUBMODULES:
        import importlib

        return importlib.import_module(f"{__name__}.{name}")
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

__all__ = [
    "CheckpointBusyError",
    "EnergyDriftWarning",
    "CheckpointError",
    "ConicalPendulum",
    "Elements",
    "Event",
    "Events",
    "Kepler",
    "RadialKepler",
    "SimplePendulum",
    "Simulation",
    "SphericalPendulum",
    "System",
    "Trajectory",
    "TwoBody",
    "areal_velocity",
    "conical_pendulum",
    "elements",
    "integrate",
    "kepler_period",
    "open",
    "orbit_radius",
    "pendulum_period",
    "propagate_kepler",
    "resume",
    "simd_level",
    "small_angle_period",
    "state_from_elements",
]
