"""Events: the times where an orbit passes pericentre or apocentre, or where a state
component crosses a value, located by the engine on the method's own trajectory.

    >>> traj = kf.integrate(kf.Kepler(), y0, dt, steps, events=[kf.Event("pericentre")])
    >>> traj.events.t            # every pericentre passage of every orbit
    >>> traj.events.periods()    # per orbit: the times between successive passages
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np
from numpy.typing import NDArray

from . import _validation as check

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: Event kinds a system with a centre has: its apsides, where r·v (ṙ in polar form)
#: changes sign, rising through pericentre and falling through apocentre.
APSIDES = ("pericentre", "apocentre")
CENTRED_SYSTEMS = ("Kepler", "RadialKepler", "TwoBody")


@dataclass(frozen=True)
class Event:
    """An event to watch for: `Event("pericentre")`, `Event("apocentre")` (Kepler,
    RadialKepler, TwoBody of its relative coordinate), or `Event.crossing(index, value,
    direction)` (any system). `terminal=True` stops that orbit at its first such event
    (status "event")."""

    kind: str
    index: int = 0
    value: float = 0.0
    direction: int = 0
    terminal: bool = False

    def __post_init__(self) -> None:
        if not isinstance(self.kind, str) or self.kind not in APSIDES + ("crossing",):
            raise ValueError(
                f"events: unknown event kind {self.kind!r}; expected 'pericentre', 'apocentre' "
                "or Event.crossing(index, value, direction)"
            )
        object.__setattr__(self, "index", check.count("events: crossing index", self.index))
        object.__setattr__(self, "value", check.finite("events: crossing value", self.value))
        direction = check.count("events: crossing direction", self.direction + 1, maximum=2) - 1
        object.__setattr__(self, "direction", direction)
        if not isinstance(self.terminal, (bool, np.bool_)):
            raise TypeError(f"events: terminal must be a bool, got {self.terminal!r}")
        object.__setattr__(self, "terminal", bool(self.terminal))

    @classmethod
    def crossing(cls, index: int, value: float = 0.0, direction: int = 0, *, terminal: bool = False) -> "Event":
        """Component `index` of the state crosses `value`: upward only (direction +1),
        downward only (−1) or both (0)."""
        return cls("crossing", index, value, direction, terminal)

    def label(self) -> str:
        if self.kind != "crossing":
            return self.kind
        arrow = {1: "up", -1: "down", 0: "any"}[self.direction]
        return f"crossing:{self.index}:{self.value:g}:{arrow}"

    def _core(self) -> tuple[str, int, float, int, bool]:
        return (self.kind, self.index, self.value, self.direction, self.terminal)

    def record(self) -> dict[str, Any]:
        """The event as a checkpoint or run file stores it (JSON)."""
        return {"kind": self.kind, "index": self.index, "value": self.value, "direction": self.direction, "terminal": self.terminal}

    @classmethod
    def from_record(cls, record: dict[str, Any]) -> "Event":
        return cls(record["kind"], record["index"], record["value"], record["direction"], record["terminal"])


def events_argument(system: Any, events: Any) -> tuple[Event, ...]:
    """The `events=` argument, checked against the system before any work."""
    if events is None:
        return ()
    if isinstance(events, (Event, str)):
        events = [events]
    try:
        items = list(events)
    except TypeError:
        raise TypeError(f"events: expected a sequence of kf.Event, got {events!r}") from None
    out = []
    for e in items:
        if isinstance(e, str):
            e = Event(e)
        if not isinstance(e, Event):
            raise TypeError(f"events: expected kf.Event items, got {e!r}")
        if e.kind in APSIDES and system.name not in CENTRED_SYSTEMS:
            raise ValueError(
                f"events: {e.kind!r} is defined for Kepler, RadialKepler and TwoBody, not for "
                f"{system.name}; use Event.crossing(index, value) instead"
            )
        if e.kind == "crossing" and e.index >= system.dim:
            raise ValueError(f"events: crossing index {e.index} is outside the state of {system.name} (dim {system.dim})")
        out.append(e)
    return tuple(out)


def t_eval_argument(t_eval: Any, dt: float, steps: int) -> FloatArray:
    """`t_eval` as a float array, checked: 1-D, finite, monotonic in the direction of
    the run, within [0, steps·dt]."""
    t = check.float_array("t_eval", t_eval)
    if t.ndim != 1:
        raise ValueError(f"t_eval: expected a 1-D array of times, got shape {t.shape}")
    if not np.all(np.isfinite(t)):
        raise ValueError("t_eval: every time must be finite")
    end = steps * dt
    lo, hi = min(0.0, end), max(0.0, end)
    if t.size and (t.min() < lo or t.max() > hi):
        raise ValueError(f"t_eval: times must lie within the run, [{lo}, {hi}] (steps * dt); got {t.min()} .. {t.max()}")
    forward = np.diff(t) * math.copysign(1.0, dt)
    if np.any(forward < 0):
        raise ValueError("t_eval: times must be monotonic in the direction of the run (increasing for dt > 0, decreasing for dt < 0)")
    return np.ascontiguousarray(t)


@dataclass(frozen=True, eq=False)
class Events:
    """The events of a run as flat arrays, by orbit, then in the order the run met them
    (increasing time; decreasing when integrating backwards): `orbit` (the orbit's flat
    index in the batch, 0 for a lone state), `event` (index into the `events` given),
    `t`, `y` `(n_events, dim)` (the state at the event)."""

    orbit: IntArray
    event: IntArray
    t: FloatArray
    y: FloatArray
    kinds: tuple[Event, ...] = ()
    batch_shape: tuple[int, ...] = ()
    system: Any = field(default=None, repr=False, compare=False)

    def __len__(self) -> int:
        return int(self.t.shape[0])

    def __repr__(self) -> str:
        kinds = ", ".join(e.label() for e in self.kinds)
        return f"Events({len(self)} events of [{kinds}] in {self.n_orbits} orbit(s))"

    @property
    def n_orbits(self) -> int:
        return int(np.prod(self.batch_shape, dtype=np.int64))

    def select(self, event: int | None = None, orbit: int | None = None) -> "Events":
        """The events of one kind (index into the `events` given) and/or of one orbit."""
        keep = np.ones(len(self), dtype=bool)
        if event is not None:
            keep &= self.event == event
        if orbit is not None:
            keep &= self.orbit == orbit
        return Events(self.orbit[keep], self.event[keep], self.t[keep], self.y[keep], self.kinds, self.batch_shape, self.system)

    def _per_orbit(self, values: FloatArray, event: int) -> FloatArray:
        """`values` (one per event of kind `event`) as `batch_shape + (k,)` differences
        between each orbit's successive events, NaN-padded."""
        chosen = self.event == event
        orbit, v = self.orbit[chosen], values[chosen]
        n = self.n_orbits
        counts = np.bincount(orbit, minlength=n)
        k = max(int(counts.max(initial=0)) - 1, 0)
        out = np.full((n, k), np.nan)
        if len(v) > 1:
            same = orbit[1:] == orbit[:-1]
            diffs = (v[1:] - v[:-1])[same]
            where = orbit[1:][same]
            starts = np.concatenate([[0], np.cumsum(counts)])[where]
            position = np.arange(1, len(v))[same] - starts - 1
            out[where, position] = diffs
        return out.reshape(self.batch_shape + (k,))

    def periods(self, event: int = 0) -> FloatArray:
        """Per orbit, the times between its successive events of kind `event`: shape
        `batch_shape + (k,)` (k = the most any orbit has, NaN-padded), e.g. the periods
        of a pendulum from its upward zero crossings, or of an orbit from its pericentres."""
        return self._per_orbit(self.t, event)

    def apsidal_advance(self, event: int = 0) -> FloatArray:
        """Per orbit, the advance of the apsis (radians) from each event of kind `event`
        (normally a pericentre) to the next: the angle the position turned in the orbital
        plane, about the angular momentum, less one full turn (positive: prograde).
        Shape as `periods`."""
        if self.system is None or self.system.name not in CENTRED_SYSTEMS:
            raise ValueError("apsidal_advance: defined for the events of Kepler, RadialKepler and TwoBody")
        turned = self._per_orbit(_orbit_angle(self.system, self.y), event)
        if self.system.name == "RadialKepler":
            return turned - 2 * np.pi  # φ is carried continuously, turns included
        # An in-plane angle is known modulo 2π: the advance is the wrapped difference.
        return np.mod(turned + np.pi, 2 * np.pi) - np.pi

    def apsidal_angles(self, event: int = 0) -> FloatArray:
        """Per orbit, the angle turned between successive events of kind `event`:
        2π + `apsidal_advance(event)`."""
        return self.apsidal_advance(event) + 2 * np.pi


def _orbit_angle(system: Any, y: FloatArray) -> FloatArray:
    """The angle of each state's (relative) position in its orbital plane, from a fixed
    axis of that plane, increasing in the sense of the motion."""
    name = system.name
    if name == "RadialKepler":
        return np.asarray(y[:, 1], dtype=np.float64)
    if name == "TwoBody":
        r, v = y[:, 0:3] - y[:, 3:6], y[:, 6:9] - y[:, 9:12]
    else:
        r, v = y[:, 0:3], y[:, 3:6]
    h = np.cross(r, v)
    hn = h / np.linalg.norm(h, axis=-1, keepdims=True)
    # A fixed in-plane axis: the plane's projection of x (or of y when h is along x).
    ref = np.where(np.abs(hn[:, :1]) < 0.9, np.array([[1.0, 0.0, 0.0]]), np.array([[0.0, 1.0, 0.0]]))
    e1 = ref - np.sum(ref * hn, axis=-1, keepdims=True) * hn
    e1 /= np.linalg.norm(e1, axis=-1, keepdims=True)
    e2 = np.cross(hn, e1)
    return np.arctan2(np.sum(r * e2, axis=-1), np.sum(r * e1, axis=-1))


def empty_events(kinds: Sequence[Event], batch_shape: tuple[int, ...], dim: int, system: Any) -> Events:
    return Events(
        np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64), np.zeros(0), np.zeros((0, dim)),
        tuple(kinds), batch_shape, system,
    )


def gather(parts: Sequence[tuple[IntArray, IntArray, FloatArray, FloatArray]], kinds: Sequence[Event],
           batch_shape: tuple[int, ...], dim: int, system: Any) -> Events:
    """One `Events` from the engine's takes, in the order they were taken (each by orbit,
    then in the order met): sorted by orbit, each orbit's events kept in run order."""
    if not parts:
        return empty_events(kinds, batch_shape, dim, system)
    def joined(i: int) -> Any:
        return parts[0][i] if len(parts) == 1 else np.concatenate([p[i] for p in parts])

    orbit = np.asarray(joined(0), dtype=np.int64)
    event = np.asarray(joined(1), dtype=np.int64)
    t = joined(2)
    y = np.ascontiguousarray(joined(3)[:, :dim])
    if orbit.size > 1 and not bool(np.all(orbit[1:] >= orbit[:-1])):
        # Several takes: merged by orbit, each orbit's events kept in run order.
        order = np.argsort(orbit, kind="stable")
        orbit, event, t, y = orbit[order], event[order], t[order], y[order]
    return Events(orbit, event, t, y, tuple(kinds), batch_shape, system)
