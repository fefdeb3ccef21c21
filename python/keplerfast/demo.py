"""The main job on built-in defaults: one eccentric Kepler orbit integrated for many
periods by each method, checked against the exact solution. `keplerfast demo` prints
`format_table(run())`; any method of `kf.Kepler().methods` may be compared."""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Iterable, Sequence

import numpy as np

from . import _validation as check
from .analytic import kepler_period, propagate_kepler, state_from_elements
from .simulation import integrate
from .systems import Kepler

METHODS = ("leapfrog", "yoshida4", "yoshida6", "yoshida8", "rk4")
STEPS = 1_000_000
ECCENTRICITY = 0.6
STEPS_PER_ORBIT = 2000


@dataclass(frozen=True)
class DemoRow:
    """One method's result. Errors are relative: energy |ΔE/E0| and angular momentum
    |Δh|/|h0| are maxima over every step (monitored inside the kernel); the position
    error is |r − r_exact| / a at the end."""

    method: str
    steps: int
    seconds: float
    steps_per_second: float
    max_energy_error: float
    max_angular_momentum_error: float
    position_error: float


def orbit(e: float) -> tuple[Kepler, np.ndarray, float]:
    """The demo's system (GM = 1), its initial state (a = 1, at pericentre) and period."""
    system = Kepler(gm=1.0)
    return system, state_from_elements(system.gm, 1.0, e), float(kepler_period(system.gm, 1.0))


def run(
    steps: int = STEPS,
    e: float = ECCENTRICITY,
    methods: Iterable[str] = METHODS,
    steps_per_orbit: int = STEPS_PER_ORBIT,
) -> list[DemoRow]:
    """Integrates the orbit of eccentricity `e` for `steps` steps of P / steps_per_orbit
    with each method. Steps per second come from a plain run; the errors from a second,
    monitored run of the same steps (monitoring costs time, not accuracy)."""
    steps = check.count("steps", steps, minimum=1)
    e = check.non_negative("e", e)
    if e >= 1.0:
        raise ValueError(f"e: the demo needs a bound orbit, 0 <= e < 1, got {e}")
    steps_per_orbit = check.count("steps_per_orbit", steps_per_orbit, minimum=1)
    system, y0, period = orbit(e)
    methods = list(methods)
    valid = system.methods
    unknown = [m for m in methods if m not in valid]
    if not methods or unknown:
        raise ValueError(f"methods: unknown or missing method(s) {unknown}; valid methods are {', '.join(valid)}")
    dt = period / steps_per_orbit
    rows = []
    for method in methods:
        start = time.perf_counter()
        integrate(system, y0, dt, steps, method)
        seconds = time.perf_counter() - start
        traj = integrate(system, y0, dt, steps, method, monitor=True)
        # At the time the run reached: steps × dt, or for a time-transformed method (whose
        # dt is a step in its own time) the physical time it carried along.
        reference = propagate_kepler(system.gm, y0, float(np.asarray(traj.t)[-1]))
        rows.append(
            DemoRow(
                method=method,
                steps=steps,
                seconds=seconds,
                steps_per_second=steps / seconds,
                max_energy_error=float(traj.max_energy_error),
                max_angular_momentum_error=float(traj.max_angular_momentum_error),
                position_error=float(np.linalg.norm(traj.final[:3] - reference[:3])),
            )
        )
    return rows


def format_table(rows: Sequence[DemoRow], e: float = ECCENTRICITY, steps_per_orbit: int = STEPS_PER_ORBIT) -> str:
    """The rows as an aligned text table, with a line saying what was run."""
    steps = rows[0].steps if rows else 0
    width = max([len("method"), *(len(r.method) for r in rows)])
    lines = [
        f"Kepler orbit, GM = 1, a = 1, e = {e:g}, from pericentre: {steps:,} steps of P/{steps_per_orbit} "
        f"({steps / steps_per_orbit:g} orbits)",
        "",
        f"{'method':<{width}} {'steps/s':>10} {'max |dE/E0|':>12} {'max |dh|/|h0|':>14} {'|dr|/a at end':>14}",
    ]
    for r in rows:
        lines.append(
            f"{r.method:<{width}} {r.steps_per_second:>10.3e} {r.max_energy_error:>12.3e} "
            f"{r.max_angular_momentum_error:>14.3e} {r.position_error:>14.3e}"
        )
    return "\n".join(lines)
