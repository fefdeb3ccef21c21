"""Shared catalogue for the reliability tests: every public system with a regular
sample state; the domain of each of its parameters is read from the system itself (the
core's registration), never restated here.

A system that has not landed yet in `keplerfast` is simply absent from `systems()`;
`test_validation.test_every_public_name_is_covered` fails when `keplerfast.__all__`
grows a name that no reliability test knows about.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

import keplerfast as kf


@dataclass(frozen=True)
class SystemCase:
    cls_name: str
    kwargs: dict[str, Any]
    #: A regular state, well away from any singularity.
    state: tuple[float, ...]
    #: Extra regular states, for batches.
    others: tuple[tuple[float, ...], ...] = field(default_factory=tuple)

    @property
    def cls(self) -> type:
        return getattr(kf, self.cls_name)

    def _named(self, domain: str, optional: bool) -> tuple[str, ...]:
        return tuple(n for n, (d, o) in self.cls.parameter_domains().items() if d == domain and o == optional)

    @property
    def positive(self) -> tuple[str, ...]:
        """Parameters that must be finite and positive."""
        return self._named("positive", False)

    @property
    def finite(self) -> tuple[str, ...]:
        """Parameters that must be finite (any sign, zero allowed)."""
        return self._named("finite", False)

    @property
    def non_negative(self) -> tuple[str, ...]:
        """Parameters that must be finite and non-negative."""
        return self._named("non_negative", False)

    @property
    def optional_positive(self) -> tuple[str, ...]:
        """Parameters that are optional (None allowed) but positive when given."""
        return self._named("positive", True)

    def make(self, **overrides: Any) -> Any:
        return self.cls(**{**self.kwargs, **overrides})

    @property
    def id(self) -> str:
        extra = ",".join(f"{k}={v}" for k, v in self.kwargs.items())
        return f"{self.cls_name}({extra})"


_ALL_CASES = [
    SystemCase(
        "Kepler",
        {},
        (1.0, 0.0, 0.0, 0.0, 1.2, 0.0),
        others=((1.0, 0.2, 0.1, -0.1, 0.9, 0.05), (-0.7, 0.4, 0.0, -0.3, -1.1, 0.2)),
    ),
    SystemCase(
        "Kepler",
        {"c": 50.0},
        (1.0, 0.0, 0.0, 0.0, 1.2, 0.0),
        others=((1.0, 0.2, 0.1, -0.1, 0.9, 0.05),),
    ),
    SystemCase(
        "RadialKepler",
        {},
        (1.0, 0.0, 0.05, 1.1),
        others=((1.3, 0.5, -0.1, 0.6), (0.8, 2.0, 0.0, 1.5)),
    ),
    SystemCase(
        "SimplePendulum",
        {},
        (0.5, 0.1),
        others=((-1.0, 0.3), (2.0, -0.5)),
    ),
    SystemCase(
        "SphericalPendulum",
        {},
        (1.0, 0.0, 0.1, 0.8),
        others=((0.7, 1.0, -0.2, 1.5), (2.0, -1.0, 0.3, -0.4)),
    ),
    SystemCase(
        "TwoBody",
        {"m1": 1.0, "m2": 0.5},
        (1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.5, 0.0, 0.0, -1.0, 0.0),
        others=((0.0, 1.0, 0.0, 0.0, -0.5, 0.1, -0.6, 0.0, 0.0, 0.4, 0.3, 0.0),),
    ),
]


def _works(case: SystemCase) -> bool:
    """Whether the case's system exists and integrates (the core may lag the Python)."""
    if not hasattr(kf, case.cls_name):
        return False
    try:
        kf.integrate(case.make(), np.array(case.state), 1e-3, 1)
    except ValueError as exc:
        if "unknown system" in str(exc):
            return False
        raise
    return True


def systems(integrable: bool = False) -> list[SystemCase]:
    """The catalogue's cases whose class exists (and integrates, when asked)."""
    out = [c for c in _ALL_CASES if hasattr(kf, c.cls_name)]
    return [c for c in out if _works(c)] if integrable else out


def batch_of(case: SystemCase, n: int) -> np.ndarray:
    """n regular states of `case`, all distinct."""
    base = [case.state, *case.others]
    rows = []
    for i in range(n):
        row = np.array(base[i % len(base)], dtype=float)
        rows.append(row * (1.0 + 1e-3 * i))
    return np.array(rows)


def value_in(message: str, value: Any) -> bool:
    """Whether an error message shows the offending value."""
    shown = {repr(value), str(value)}
    if isinstance(value, float) or isinstance(value, (int, np.integer)) and not isinstance(value, bool):
        f = float(value)
        shown |= {repr(f), str(f), f"{f:g}"}
        if math.isnan(f):
            shown.add("nan")
        if f == 0.0:
            shown.add("0.0")
    return any(s in message for s in shown)
