"""`events`: the cost of watching for events. A batch run with two non-terminal events
(pericentre and apocentre) against the same run without events, timed in interleaved
rounds, for the leapfrog and yoshida4 at dt = P/1000 (G*M = 1, a = 1, e = 0.5, random
orientation and phase): every step evaluates r·v on every orbit, and each of the two
passages per orbit is located by root finding on the method's sub-steps. A third run
watches a crossing that never fires (x through 100): a crossing's watch also evaluates
the system's vector field at every step (for two crossings inside one step), so it is
the per-step cost of a crossing, not of the apsides' watch.
"""

from __future__ import annotations

from typing import Any

import numpy as np

import keplerfast as kf
from peers import measure

from . import register
from .common import PERIOD, Context, Meas, fmt_ns, fmt_ratio, timed

DT = PERIOD / 1000
METHODS = ("leapfrog", "yoshida4")
APSIDES = (kf.Event("pericentre"), kf.Event("apocentre"))
NEVER = (kf.Event.crossing(0, 100.0),)


def _timed(ctx: Context, y0: np.ndarray, steps: int, method: str, events: tuple, label: str) -> Meas:
    def call() -> kf.Trajectory:
        return kf.integrate(ctx.kepler, y0, DT, steps, method=method, threads=1, events=events)

    timing, traj = measure(call, repeats=ctx.repeats_for(0.3), warmup=1)
    found = 0 if traj.events is None else len(traj.events)
    return Meas(label=label, code="keplerfast", n=y0.shape[0], steps=steps, dt=DT, **timed(timing),
                final_energy_error=float("nan"), threads=1,
                info={"method": method, "events": [e.label() for e in events], "found": found})


def _per_event(m: Meas, plain: Meas) -> str:
    """The run's time beyond the run without events, per event found: the whole cost of
    events (the watch at every step included) in the unit that the 1.3x target sets a
    budget in (0.3 x the step's cost x the steps between two events)."""
    found = m.info["found"]
    return fmt_ns((m.seconds - plain.seconds) * 1e9 / found) if found else "-"


@register("events", "cost of two non-terminal events (pericentre, apocentre) on a batch", order=70)
def events(ctx: Context) -> dict[str, Any]:
    n, steps = (1_000, 2_000) if ctx.quick else (4_000, 5_000)
    y0 = ctx.orbits(n)
    ctx.say(f"{n} orbits x {steps} steps of dt = P/1000 (e = 0.5), 1 thread, compensated; "
            "ns per orbit-step, median of interleaved rounds (lower is better)")
    rows, targets, out, budgets = [], [], [], []
    for method in METHODS:
        plain, idle, watched = ctx.interleave([
            lambda: _timed(ctx, y0, steps, method, (), f"{method}, no events"),
            lambda: _timed(ctx, y0, steps, method, NEVER, f"{method}, a crossing never met"),
            lambda: _timed(ctx, y0, steps, method, APSIDES, f"{method}, pericentre + apocentre"),
        ])
        assert plain is not None and idle is not None and watched is not None
        ratio = watched.seconds / plain.seconds
        for m in (plain, idle, watched):
            rows.append([m.label, fmt_ns(m.ns_per_orbit_step), fmt_ns(m.ns_min), f"{m.spread:.0%}",
                         str(m.repeats), str(m.info["found"]), fmt_ratio(m.seconds / plain.seconds),
                         _per_event(m, plain)])
        out += [plain.to_json(), idle.to_json(), watched.to_json()]
        if watched.info["found"]:
            budgets.append(f"{method} {fmt_ns(0.3 * plain.seconds * 1e9 / watched.info['found'])} ns")
        targets.append(ctx.target(f"{method}: two non-terminal events cost <= 1.3x the run without",
                                  value=ratio, limit=1.3, shown=f"{ratio:.2f}x", of=[plain, watched],
                                  ratio_of=(watched, plain)))
    ctx.table(["run", "ns/orbit-step", "min", "spread", "reps", "events found", "time / no events",
               "extra ns / event"], rows)
    if budgets:
        ctx.say("what an event may cost within 1.3x, from the runs without events: " + ", ".join(budgets))
    return {"rows": out, "targets": targets}
