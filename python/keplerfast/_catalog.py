"""The systems keplerfast exports, by class name, and their plain-data form (class name
plus field values) that checkpoints and output files hold instead of pickles."""

from __future__ import annotations

import dataclasses
import re
from typing import Any

from .systems import System


def system_classes() -> dict[str, type[System]]:
    """Every system class the package exports (so a system added to `__all__` is
    picked up without a change here), by class name."""
    import keplerfast

    found = {}
    for name in keplerfast.__all__:
        obj = getattr(keplerfast, name, None)
        if isinstance(obj, type) and issubclass(obj, System) and obj is not System:
            found[obj.__name__] = obj
    return found


def cli_name(cls: type[System]) -> str:
    """`SphericalPendulum` → `spherical-pendulum`."""
    return re.sub(r"(?<!^)(?=[A-Z])", "-", cls.__name__).lower()


def parameters(system: System) -> dict[str, Any]:
    """The values of a system's constructor fields (None kept: it is a choice, e.g.
    `c=None` for Newtonian)."""
    values = {}
    for f in dataclasses.fields(system):
        if not f.init:
            continue
        v = getattr(system, f.name)
        if not (v is None or isinstance(v, (bool, int, float, str))):
            raise TypeError(f"system: field {f.name} = {v!r} cannot be stored as plain data")
        values[f.name] = v
    return values


def to_record(system: System) -> dict[str, Any]:
    return {"class": type(system).__name__, "parameters": parameters(system)}


def from_record(record: Any) -> System:
    """Rebuilds a system from `to_record`'s output; only exported classes are built."""
    if not isinstance(record, dict) or not isinstance(record.get("class"), str):
        raise ValueError(f"system record: expected {{'class': name, 'parameters': {{...}}}}, got {record!r}")
    classes = system_classes()
    cls = classes.get(record["class"])
    if cls is None:
        raise ValueError(
            f"system record: unknown system {record['class']!r}; this keplerfast has {', '.join(sorted(classes))}"
        )
    params = record.get("parameters", {})
    if not isinstance(params, dict):
        raise ValueError(f"system record: parameters must be a mapping, got {params!r}")
    try:
        return cls(**params)
    except TypeError as exc:
        raise ValueError(f"system record: {record['class']} does not take these parameters ({exc})") from None

