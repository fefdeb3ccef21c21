"""The exact Kepler drift against REBOUND's.

`drift`: 1024 orbits (quick 256), e uniform in [0, 0.7], a = 1, GM = 1, random orientation
and phase, 2000 steps (quick 200) at dt = P/137.3, P/10 and P/2, plain sums, on each
thread count of `--threads`:
  * keplerfast `kepler` (an exact Kepler drift per step) and `wh` on `Kepler(c=1e4)` (a
    relativistic kick and an exact drift per step);
  * REBOUND WHFast, the orbits as test particles of one simulation (one Kepler drift per
    orbit-step; REBOUND runs on one thread), and REBOUND's two-body loop (WHFast, a Python
    loop over two-body simulations; 1/8 of the orbits, time scaled to all);
  * `kf.propagate_kepler` to one time per state, P/10 and 1000.37 P (16 copies of the
    orbits, so the call's fixed cost is amortised), one thread, against the WHFast step
    at P/10, interleaved with it.
Figures: ns per orbit-step (median of interleaved repeats), ratio keplerfast / REBOUND
WHFast test particles at the same dt. Plus the accuracy row: e = 0.9, steps of P/10 that
end at the pericentre, 1000 periods, max |ΔE/E| over every step (compensated, monitor).
"""

from __future__ import annotations

import math
import os
from typing import Any

import numpy as np

import keplerfast as kf
from peers import PERIOD, energy_error, make_orbits, measure
from workloads import register
from workloads.common import Context, Meas, fmt_e, fmt_ns, fmt_ratio, timed

E_RANGE = (0.0, 0.7)
DIVISORS = (137.3, 10.0, 2.0)
C_LIGHT = 1e4
LOOP_FRACTION = 8
#: propagate_kepler's long time: many periods, not a whole number of them.
MANY_PERIODS = 1000.37


def drift_orbits(n: int) -> np.ndarray:
    """n orbits, e uniform in E_RANGE, each its own random orientation and phase."""
    es = np.random.default_rng(11).uniform(*E_RANGE, n)
    return np.concatenate([make_orbits(1, e=float(e), seed=5000 + i) for i, e in enumerate(es)])


def _time_system(ctx: Context, system: Any, y0: np.ndarray, dt: float, steps: int, method: str,
                 threads: int, label: str) -> Meas:
    """ctx.time_kf for any Kepler system (plain sums)."""
    def call():
        return kf.integrate(system, y0, dt, steps, method=method, threads=threads, compensated=False)

    timing, traj = measure(call, repeats=ctx.repeats_for(_once(call)), warmup=0)
    fin = np.asarray(traj.final).reshape(-1, 6)
    return Meas(label=label, code="keplerfast", n=y0.shape[0], steps=steps, dt=dt, **timed(timing),
                final_energy_error=float(np.nanmax(np.abs(energy_error(y0, fin)))),
                threads=threads, info={"method": method, "compensated": False})


def _once(call) -> float:
    import time
    t0 = time.perf_counter()
    call()
    return time.perf_counter() - t0


def _time_propagate(ctx: Context, y0: np.ndarray, t: float, label: str = "keplerfast propagate_kepler (1 thread)") -> Meas:
    """kf.propagate_kepler(1, y0, t) on one thread: ns per state (steps = 1)."""
    def call():
        return kf.propagate_kepler(1.0, y0, t)

    saved = os.environ.get("KEPLERFAST_NUM_THREADS")
    os.environ["KEPLERFAST_NUM_THREADS"] = "1"
    try:
        timing, fin = measure(call, repeats=ctx.repeats_for(_once(call)), warmup=0)
    finally:
        if saved is None:
            del os.environ["KEPLERFAST_NUM_THREADS"]
        else:
            os.environ["KEPLERFAST_NUM_THREADS"] = saved
    return Meas(label=label, code="keplerfast", n=y0.shape[0], steps=1, dt=t,
                **timed(timing), final_energy_error=float(np.nanmax(np.abs(energy_error(y0, fin)))),
                threads=1, info={"function": "propagate_kepler"})


def pericentre_error() -> dict[str, Any]:
    """e = 0.9, a = 1 from the pericentre at dt = P/10: every tenth step ends there."""
    e = 0.9
    y0 = np.array([1 - e, 0.0, 0.0, 0.0, math.sqrt((1 + e) / (1 - e)), 0.0])
    out = {}
    for method in ("kepler", "wh"):
        for compensated in (True, False):
            traj = kf.integrate(kf.Kepler(1.0), y0, PERIOD / 10, 10_000, method=method, compensated=compensated,
                                monitor=True)
            out[f"{method} {'compensated' if compensated else 'plain'}"] = float(np.max(traj.max_energy_error))
    return out


def drift(ctx: Context) -> dict[str, Any]:
    """keplerfast kepler / wh vs REBOUND WHFast test particles and two-body loop."""
    n = 256 if ctx.quick else 1024
    steps = 200 if ctx.quick else 2000
    y0 = drift_orbits(n)
    loop_y0 = y0[: max(1, n // LOOP_FRACTION)]
    # propagate_kepler on 16 times as many states: its per-call overhead is then below 10 %.
    prop_y0 = np.concatenate([y0] * 16)
    relativistic = kf.Kepler(1.0, c=C_LIGHT)
    newton = kf.Kepler(1.0)
    ctx.say(f"  {n} orbits, e uniform in [{E_RANGE[0]}, {E_RANGE[1]}], {steps} steps, plain sums; "
            f"REBOUND two-body loop on {loop_y0.shape[0]} orbits, time scaled; ratio = keplerfast / WHFast test particles")
    rows, runs, targets = [], [], []
    for div in DIVISORS:
        dt = PERIOD / div
        for threads in ctx.threads:
            makers = [
                lambda: _time_system(ctx, newton, y0, dt, steps, "kepler", threads, "keplerfast kepler"),
                lambda: _time_system(ctx, relativistic, y0, dt, steps, "wh", threads,
                                     f"keplerfast wh, Kepler(c={C_LIGHT:g})"),
                lambda: ctx.peer("rebound-whfast-testparticles", y0, steps, dt, label="REBOUND WHFast test particles"),
            ]
            if threads == ctx.threads[0]:
                makers.append(lambda: ctx.peer("rebound-whfast-loop", loop_y0, steps, dt,
                                               label="REBOUND WHFast two-body loop", scale=n / loop_y0.shape[0]))
                if div == 10.0:
                    makers.append(lambda: _time_propagate(ctx, prop_y0, dt))
                    # Many periods: the lane solver reduces the time modulo each period.
                    makers.append(lambda: _time_propagate(ctx, prop_y0, MANY_PERIODS * PERIOD,
                                                          f"keplerfast propagate_kepler to {MANY_PERIODS:g} P (1 thread)"))
            got = ctx.interleave(makers)
            ref = got[2]
            for m in got:
                if m is None:
                    continue
                ratio = m.ns_per_orbit_step / ref.ns_per_orbit_step if ref is not None else None
                rows.append([f"P/{div:g}", threads, m.label, fmt_ns(m.ns_per_orbit_step), fmt_ns(m.ns_min),
                             f"{m.spread:.0%}", fmt_ratio(ratio), fmt_e(m.final_energy_error)])
                runs.append({**m.to_json(), "divisor": div, "ratio_to_whfast_testparticles": ratio})
            if ref is None:
                continue
            kep, wh = got[0], got[1]
            if threads == 1 and div in (137.3, 10.0):
                targets.append(ctx.target(f"kepler ≤ 0.33× REBOUND WHFast test particles per orbit-step, P/{div:g}, 1 thread",
                                          value=kep.ns_per_orbit_step / ref.ns_per_orbit_step, limit=0.33,
                                          of=[kep, ref], ratio_of=(kep, ref)))
                targets.append(ctx.target(f"wh on Kepler(c) ≤ 0.4× REBOUND WHFast test particles, P/{div:g}, 1 thread",
                                          value=wh.ns_per_orbit_step / ref.ns_per_orbit_step, limit=0.4,
                                          of=[wh, ref], ratio_of=(wh, ref)))
            if threads == ctx.threads[0] and div == 10.0 and got[-2] is not None:
                prop = got[-2]
                targets.append(ctx.target("propagate_kepler ≤ 0.2× a REBOUND WHFast step per state, P/10, 1 thread",
                                          value=prop.ns_per_orbit_step / ref.ns_per_orbit_step, limit=0.2,
                                          of=[prop, ref], ratio_of=(prop, ref)))
    ctx.table(["dt", "threads", "code", "ns/orbit-step", "min", "spread", "÷ WHFast tp",
               "|dE/E|"], rows)
    peri = pericentre_error()
    ctx.say("  e = 0.9, dt = P/10 from the pericentre (every tenth step ends there), 1000 periods: max |ΔE/E|")
    ctx.table(["method", "max |dE/E|"], [[k, fmt_e(v)] for k, v in peri.items()])
    targets.append(ctx.target("kepler compensated: max |ΔE/E| ≤ 1e-13 at e = 0.9, steps ending at the pericentre",
                              value=peri["kepler compensated"], limit=1e-13, shown=fmt_e(peri["kepler compensated"])))
    return {"orbits": n, "steps": steps, "eccentricities": list(E_RANGE), "c": C_LIGHT, "runs": runs,
            "pericentre_max_energy_error": peri, "targets": targets}


register("drift", "exact Kepler drift: kepler and wh vs REBOUND WHFast (test particles, two-body loop), "
         "P/137.3, P/10, P/2; propagate_kepler; e = 0.9 pericentre accuracy", order=58)(drift)
