"""Throughput workloads: `ensemble` (many orbits), `single` (one long orbit), `scaling`.

All: G*M = 1, a = 1, e = 0.5, random orientation and phase, dt = P/1000. keplerfast runs
with monitor=False (the C kernels monitor nothing); "plain" is compensated=False, the
update a plain C kernel does, "compensated" the default Kahan-summed update.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from . import register
from .common import PERIOD, Context, Meas, faster, fmt_e, fmt_ns, fmt_ratio, fmt_s

DT = PERIOD / 1000
METHODS = ("leapfrog", "yoshida4")


def _ratio(a: Meas | None, b: Meas | None) -> float | None:
    if a is None or b is None or not (b.seconds > 0):
        return None
    return a.ns_per_orbit_step / b.ns_per_orbit_step


def _row(m: Meas, ratios: list[float | None]) -> list[str]:
    return [m.label, str(m.threads), fmt_ns(m.ns_per_orbit_step), fmt_ns(m.ns_min),
            f"{m.spread:.0%}", str(m.repeats), fmt_e(m.final_energy_error)] + [fmt_ratio(r) for r in ratios]


# --- ensemble --------------------------------------------------------------------------


@register("ensemble", "10^4 orbits x 2000 steps: keplerfast vs C SoA, REBOUND, numpy, heyoka", order=10)
def ensemble(ctx: Context) -> dict[str, Any]:
    n, steps = (2_000, 1000) if ctx.quick else (10_000, 2000)
    y0 = ctx.orbits(n)
    threads = ctx.threads
    t_target = 2 if 2 in threads else max(threads)
    ctx.say(f"{n} orbits x {steps} steps of dt = P/1000 (e = 0.5), threads {threads}; "
            "ns per orbit-step, median of the repeats (lower is better)")
    ctx.say("ratio columns = keplerfast time / this row's time at the same thread count "
            "(< 1: keplerfast faster); |dE/E| = max over orbits of the final energy error")
    ctx.say("keplerfast rows time the whole kf.integrate call, except \"Simulation.step only\" "
            "(the kernel, as the C peer's own clock times its kernel alone)")
    rows: list[Meas] = []
    targets = []
    heyoka = ctx.peer("heyoka-batch", y0, steps, DT, label="heyoka batch (tol eps, 1t)")
    singles: dict[str, Meas | None] = {
        "rebound": ctx.peer("rebound-leapfrog-testparticles", y0, steps, DT,
                            label="REBOUND leapfrog test particles (DKD, 1t)"),
        "numpy": ctx.peer("numpy-leapfrog", y0, steps, DT, label="numpy leapfrog (1t)"),
    }
    for method in METHODS:
        table = []
        kf_by_t: dict[int, tuple[Meas, Meas]] = {}
        kern_by_t: dict[int, Meas] = {}
        c_by_t: dict[int, Meas | None] = {}
        for t in threads:
            plain, comp, kern, c = ctx.interleave([
                lambda: ctx.time_kf(y0, DT, steps, method=method, threads=t, compensated=False,
                                    label=f"keplerfast {method} plain"),
                lambda: ctx.time_kf(y0, DT, steps, method=method, threads=t, compensated=True,
                                    label=f"keplerfast {method} compensated"),
                lambda: ctx.time_kf_step(y0, DT, steps, method=method, threads=t, compensated=False,
                                         label="  plain, Simulation.step only"),
                lambda: ctx.peer(f"c-{method}-soa", y0, steps, DT, threads=t, label=f"C SoA {method}"),
            ])
            kf_by_t[t] = (plain, comp)
            kern_by_t[t] = kern
            c_by_t[t] = c
            rows += [plain, comp, kern] + ([c] if c else [])
            table.append(_row(plain, [None, None]))
            table.append(_row(comp, [None, None]))
            table.append(_row(kern, [None, None]))
            if c:
                table.append(_row(c, [_ratio(plain, c), _ratio(comp, c)]))
        others = ([singles["rebound"], singles["numpy"]] if method == "leapfrog" else []) + [heyoka]
        for m in others:
            if m is None:
                continue
            if 1 in kf_by_t:
                p1, c1 = kf_by_t[1]
                table.append(_row(m, [_ratio(p1, m), _ratio(c1, m)]))
            else:
                table.append(_row(m, [None, None]))
            if not any(m is r for r in rows):
                rows.append(m)
        ctx.say()
        ctx.say(f"[{method}]")
        ctx.table(["code", "threads", "ns/orbit-step", "min", "spread", "reps", "|dE/E|",
                   "kf plain/this", "kf comp/this"], table)
        plain_t = kf_by_t[t_target][0]
        c_t = c_by_t.get(t_target)
        r = _ratio(plain_t, c_t)
        where = f"on {t_target} thread{'s' if t_target > 1 else ''}"
        if t_target != 2:
            where += " (the target is for 2; --threads has no 2)"
        targets.append(ctx.target(
            f"keplerfast {method} (plain, kf.integrate) at most 1.0× the C SoA kernel's time {where}",
            r, 1.0, "lower",
            shown=None if r is None else f"{plain_t.ns_per_orbit_step:.3g} / {c_t.ns_per_orbit_step:.3g} ns = {r:.2f}×",
            why_missing="C peer unavailable", of=[plain_t, c_t], ratio_of=(plain_t, c_t)))
        for t in threads:
            plain, comp = kf_by_t[t]
            rc = _ratio(comp, plain)
            targets.append(ctx.target(
                f"keplerfast {method} compensated at most 1.15× plain, {t} thread{'s' if t > 1 else ''}",
                rc, 1.15, "lower",
                shown=None if rc is None else f"{comp.ns_per_orbit_step:.3g} / {plain.ns_per_orbit_step:.3g} ns = {rc:.2f}×",
                of=[plain, comp], ratio_of=(comp, plain)))
        rk = _ratio(kern_by_t[t_target], c_t)
        if rk is not None:
            overhead = (plain_t.seconds - kern_by_t[t_target].seconds) / n * 1e9
            extra = (f"kf.integrate's set-up and result conversion add {overhead:.0f} ns per orbit, "
                     f"{overhead / steps:.2g} ns per orbit-step at {steps} steps" if overhead > 0 else
                     "kf.integrate's own overhead is within the noise here")
            ctx.say(f"  (kernel alone, Simulation.step: {rk:.2f}× the C kernel; {extra})")
            targets[-1]["kernel_only_ratio"] = rk
    if heyoka is not None:
        ctx.say(f"  heyoka: {heyoka.info.get('taylor_steps_median', '?')} Taylor steps per orbit (median) "
                f"over the span, order {heyoka.info.get('order', '?')}, batch {heyoka.info.get('batch_size', '?')}; "
                "its ns/orbit-step is the cost to cover one dt of one orbit")
    return {"n": n, "steps": steps, "dt": DT, "threads": threads, "rows": rows, "targets": targets}


# --- single ----------------------------------------------------------------------------


@register("single", "one orbit x 10^6 steps: keplerfast vs scalar C, REBOUND two-body loop", order=20)
def single(ctx: Context) -> dict[str, Any]:
    steps = 100_000 if ctx.quick else 1_000_000
    y0 = ctx.orbits(1)
    ctx.say(f"one orbit x {steps} steps of dt = P/1000 (e = 0.5), 1 thread; ns per step, "
            "median of the repeats (lower is better)")
    ctx.say("ratio columns = keplerfast (plain) time / this row's time (< 1: keplerfast faster)")
    kf_rows: dict[tuple[str, bool], Meas] = {}
    peers_: dict[str, Meas | None] = {}

    def kf_(method: str, comp: bool):
        return lambda: ctx.time_kf(y0[0], DT, steps, method=method, threads=1, compensated=comp,
                                   label=f"keplerfast {method} {'compensated' if comp else 'plain'}")

    # the contenders of each target are timed in interleaved rounds
    kf_rows[("leapfrog", False)], peers_["c-leapfrog"], peers_["rebound-leapfrog"] = ctx.interleave([
        kf_("leapfrog", False),
        lambda: ctx.peer("c-leapfrog-scalar", y0, steps, DT, label="C scalar leapfrog"),
        lambda: ctx.peer("rebound-leapfrog-loop", y0, steps, DT, label="REBOUND two-body leapfrog (DKD)"),
    ])
    kf_rows[("yoshida4", False)], peers_["c-yoshida4"] = ctx.interleave([
        kf_("yoshida4", False),
        lambda: ctx.peer("c-yoshida4-scalar", y0, steps, DT, label="C scalar yoshida4"),
    ])
    for method in METHODS:
        kf_rows[(method, True)] = kf_(method, True)()
    peers_["rebound-whfast"] = ctx.peer("rebound-whfast-loop", y0, steps, DT, label="REBOUND two-body WHFast")
    rows: list[Meas] = [kf_rows[(m, c)] for m in METHODS for c in (False, True)]
    lf, y4 = kf_rows[("leapfrog", False)], kf_rows[("yoshida4", False)]
    table = [_row(m, [None, None]) for m in rows]
    for m in peers_.values():
        if m is not None:
            rows.append(m)
            table.append(_row(m, [_ratio(lf, m), _ratio(y4, m)]))
    ctx.say()
    ctx.table(["code", "threads", "ns/step", "min", "spread", "reps", "|dE/E|",
               "kf leapfrog/this", "kf yoshida4/this"], table)
    targets = []
    for method in METHODS:
        kfm, c = kf_rows[(method, False)], peers_[f"c-{method}"]
        r = _ratio(kfm, c)
        targets.append(ctx.target(
            f"keplerfast {method} (plain, one orbit) at most 1.0× scalar C's time", r, 1.0, "lower",
            shown=None if r is None else f"{kfm.ns_per_orbit_step:.3g} / {c.ns_per_orbit_step:.3g} ns = {r:.2f}×",
            why_missing="C peer unavailable", of=[kfm, c], ratio_of=(kfm, c)))
    rb = peers_["rebound-leapfrog"]
    speedup = None if rb is None else rb.ns_per_orbit_step / lf.ns_per_orbit_step
    targets.append(ctx.target(
        "keplerfast leapfrog ≥ 4× faster than REBOUND's two-body leapfrog", speedup, 4.0, "higher",
        shown=None if speedup is None else
        f"{rb.ns_per_orbit_step:.3g} / {lf.ns_per_orbit_step:.3g} ns: {faster(speedup)}",
        why_missing="REBOUND unavailable", of=[lf, rb], ratio_of=(rb, lf)))
    wh = peers_["rebound-whfast"]
    if wh is not None:
        ctx.say(f"  (for reference: keplerfast yoshida4 is {faster(wh.ns_per_orbit_step / y4.ns_per_orbit_step)} "
                f"per step than REBOUND WHFast, whose Kepler drift is exact for two bodies: "
                f"|dE/E| {wh.final_energy_error:.1e} vs {y4.final_energy_error:.1e})")
    return {"steps": steps, "dt": DT, "rows": rows, "targets": targets}


# --- scaling ---------------------------------------------------------------------------


def _fit(x: np.ndarray, t: np.ndarray) -> tuple[float, float]:
    """t = a + b x, least squares on relative residuals (every size weighs the same)."""
    w = 1.0 / t
    A = np.stack([w, x * w], axis=1)
    (a, b), *_ = np.linalg.lstsq(A, np.ones_like(t), rcond=None)
    return float(a), float(b)


@register("scaling", "ns/orbit-step vs orbits and vs steps, linear fit, 1 -> 2 threads speed-up", order=40)
def scaling(ctx: Context) -> dict[str, Any]:
    method = "leapfrog"
    tmax = max(ctx.threads)
    tmin = min(ctx.threads)
    top_orbits = 5 if ctx.quick else 6
    top_steps = 5 if ctx.quick else 7
    ctx.say(f"keplerfast {method} plain (compensated=False, monitor=False), dt = P/1000, e = 0.5; "
            "seconds and ns per orbit-step, median of the repeats")
    y_big = ctx.orbits(10 ** top_orbits)
    result: dict[str, Any] = {"method": method}

    def sweep(kind: str, sizes: list[tuple[int, int]], threads: list[int]) -> dict[str, Any]:
        meas: dict[int, list[Meas]] = {t: [] for t in threads}
        for n, steps in sizes:
            for t in threads:
                meas[t].append(ctx.time_kf(y_big[:n], DT, steps, method=method, threads=t,
                                           compensated=False, label=f"{n} x {steps}"))
        cols = ["orbits", "steps", "orbit-steps"]
        for t in threads:
            cols += [f"{t}t time", f"{t}t ns/o-s", "spread", "reps"]
        if len(threads) > 1:
            cols.append(f"{threads[0]}->{threads[-1]}t speed-up")
        table = []
        for i, (n, steps) in enumerate(sizes):
            r = [str(n), str(steps), f"{n * steps:.0e}"]
            for t in threads:
                m = meas[t][i]
                r += [fmt_s(m.seconds), fmt_ns(m.ns_per_orbit_step), f"{m.spread:.0%}", str(m.repeats)]
            if len(threads) > 1:
                r.append(f"{meas[threads[0]][i].seconds / meas[threads[-1]][i].seconds:.2f}×")
            table.append(r)
        ctx.say()
        ctx.say(f"[{kind}]")
        ctx.table(cols, table)
        fits = {}
        x = np.array([n * s for n, s in sizes], dtype=float)
        for t in threads:
            a, b = _fit(x, np.array([m.seconds for m in meas[t]]))
            fits[t] = {"a_seconds": a, "b_ns_per_orbit_step": b * 1e9}
            ctx.say(f"  fit ({t} thread{'s' if t > 1 else ''}): time = a + b·(orbit-steps), "
                    f"a = {a * 1e6:.1f} µs, b = {b * 1e9:.3g} ns per orbit-step")
        return {"sizes": sizes, "rows": {t: meas[t] for t in threads}, "fit": fits}

    orbit_sizes = [(10 ** k, 100) for k in range(2, top_orbits + 1)]
    thr = sorted({tmin, tmax})
    result["orbits"] = sweep(f"orbits 10^2 .. 10^{top_orbits} at 100 steps", orbit_sizes, thr)
    step_sizes = [(100, 10 ** k) for k in range(2, top_steps + 1)]
    result["steps"] = sweep(f"steps 10^2 .. 10^{top_steps} for 100 orbits ({tmax} threads)", step_sizes, [tmax])
    if len(thr) > 1:
        rows = result["orbits"]["rows"]
        i = [n for n, _ in orbit_sizes].index(10 ** 4)
        s = rows[tmin][i].seconds / rows[tmax][i].seconds
        result["speedup_1e4_orbits"] = s
        ctx.say(f"  speed-up {tmin} -> {tmax} threads at 10^4 orbits x 100 steps: {s:.2f}× "
                f"(ideal {tmax / tmin:.0f}×; the machine's cores are shared, so this is a lower bound)")
    return result
