"""`work_precision`: wall time against the energy error reached, keplerfast vs heyoka/DOP853.

1000 orbits (quick: 100), e = 0.5, over 100 periods (quick: 10), 1 thread for everyone.
keplerfast: every fixed-step symplectic method (kf.Kepler().methods minus rk4 and logh),
plain and compensated, at dt = P/N for N on a doubling grid 50 .. 3000 (quick: .. 1600);
a method's sweep stops once its error stops improving or is below 1e-14. The time is that
of kf.integrate with monitor=False (what a run costs); the error is the max over orbits of
max_energy_error, the running maximum over EVERY step, from one more run of the same
configuration with monitor=True (the monitor changes no bit of the trajectory). Full:
median of >= 3 repeats after a warm-up; quick: median of 3, no warm-up. Then for each
reported level, the N at which each competitive method crosses it is interpolated (power
law between the bracketing grid points) and measured too ("refined" points). The targets
are judged on a head-to-head re-run: the two fastest configurations reaching the level and
heyoka at the target's tolerance, timed in interleaved rounds.

heyoka: batch mode at tol 1e-9, 1e-12, 1e-15; its error is the max over orbits of the FINAL
energy error (it saves no intermediate states), which can only understate its peak error.
scipy DOP853 (rtol 1e-9, 1e-12) on 10 orbits stacked into one ODE, time scaled to the full
orbit count (x n/10), final energy error.

KEPLERFAST_BENCH_METHODS="m1,m2,..." restricts the sweep to those methods (both
work-precision workloads), for a shorter run on a loaded machine.
"""

from __future__ import annotations

import math
import os
from typing import Any

import keplerfast as kf

from . import register
from .common import PERIOD, Context, faster, fmt_e, fmt_s

GRID = (50, 100, 200, 400, 800, 1600, 3000)
GRID_QUICK = GRID[:-1]
# An exact Kepler drift has no truncation error on this problem: any step serves, so its
# sweep starts at a few steps per period.
GRID_EXACT_DRIFT = (2, 5, 10, 20, 50)
LEVELS = (1e-8, 1e-12)
EXCLUDE = {"rk4", "logh"}          # not symplectic / not fixed-step in physical time (and logh*)
HEYOKA_TOLS = (1e-9, 1e-12, 1e-15)
SCIPY_TOLS = ((1e-9, 1e-12), (1e-12, 1e-15))   # (rtol, atol)
SCIPY_ORBITS = 10
STOP_ERROR = 1e-14                 # a sweep stops below this (100x under the lowest level)


def chosen_methods(have: list[str]) -> list[str]:
    """`have`, or those of them KEPLERFAST_BENCH_METHODS names (comma-separated), for a
    shorter sweep on a loaded machine; names another system offers are passed over."""
    env = os.environ.get("KEPLERFAST_BENCH_METHODS")
    if not env:
        return have
    wanted = {m.strip() for m in env.split(",") if m.strip()}
    chosen = [m for m in have if m in wanted]
    if not chosen:
        raise ValueError(f"KEPLERFAST_BENCH_METHODS: none of {env!r} is among {', '.join(have)}")
    return chosen


def _methods() -> list[str]:
    first = ["leapfrog", "yoshida4", "yoshida6", "yoshida8", "blanesmoan4", "blanesmoan6",
             "kahanli6", "kahanli8", "mclachlan8"]
    have = list(kf.Kepler().methods)
    ordered = [m for m in first if m in have] + [m for m in have if m not in first and not _excluded(m)]
    return chosen_methods(ordered)


def _excluded(method: str) -> bool:
    return method in EXCLUDE or method.startswith("logh")


def _exact_drift(method: str) -> bool:
    """Methods built on the exact Kepler flow: exact (to round-off) for the pure Kepler problem."""
    return method == "kepler" or method.startswith("wh")


def _max_error(y0, periods: int, method: str, comp: bool, N: int) -> tuple[float, int]:
    """(max over orbits and every step of |dE/E|, orbits not ok) of one monitored run: the
    monitor changes no bit of the trajectory, so it is the timed run's error too."""
    traj = kf.integrate(kf.Kepler(1.0), y0, PERIOD / N, periods * N, method=method, threads=1,
                        compensated=comp, monitor=True)
    return float(max(traj.max_energy_error)), int((traj.status != "ok").sum())


def _point(ctx: Context, y0, periods: int, method: str, comp: bool, N: int, refined=False) -> dict:
    quick = ctx.quick and ctx.min_repeats is None
    m = ctx.time_kf(y0, PERIOD / N, periods * N, method=method, threads=1, compensated=comp,
                    monitor=False, repeats=3 if quick else None, warmup=not quick)
    error, not_ok = _max_error(y0, periods, method, comp, N)
    return {"N": N, "dt": PERIOD / N, "steps": periods * N, "seconds": m.seconds,
            "seconds_min": m.seconds_min, "spread": m.spread, "repeats": m.repeats,
            "error": error, "final_error": m.final_energy_error,
            "orbits_not_ok": not_ok, "refined": refined}


@register("work_precision", "wall time vs max energy error: every method vs heyoka and DOP853", order=30)
def work_precision(ctx: Context) -> dict[str, Any]:
    n, periods = (100, 10) if ctx.quick else (1000, 100)
    cap = 1.0 if ctx.quick else 30.0   # seconds: a sweep stops before a run longer than this
    grid = GRID_QUICK if ctx.quick else GRID
    y0 = ctx.orbits(n)
    ctx.say(f"{n} orbits x {periods} periods, e = 0.5, 1 thread; keplerfast at dt = P/N timed with monitor=False, "
            "error = max over orbits and over every step of |dE/E| (from a monitored run)")
    curves: list[dict[str, Any]] = []
    for method in _methods():
        for comp in (False, True):
            pts: list[dict] = []
            for N in (GRID_EXACT_DRIFT if _exact_drift(method) else grid):
                if pts and pts[-1]["seconds"] * N / pts[-1]["N"] > cap:
                    break
                try:
                    p = _point(ctx, y0, periods, method, comp, N)
                except Exception as exc:  # a method new to the library must not sink the sweep
                    ctx.say(f"  (skipped {method} {'compensated' if comp else 'plain'} at P/{N}: "
                            f"{type(exc).__name__}: {str(exc).strip()[:160]})")
                    break
                pts.append(p)
                e = p["error"]
                if e is None or not math.isfinite(e) or e <= STOP_ERROR:
                    break
                if len(pts) >= 2 and e < 1e-9 and e > pts[-2]["error"] / 1.5:
                    break  # round-off floor: a smaller dt buys nothing
            if pts:
                curves.append({"label": f"{method} {'compensated' if comp else 'plain'}",
                               "kind": "keplerfast", "method": method, "compensated": comp, "points": pts})

    # refinement: interpolate the N where each competitive curve crosses a level. Each
    # curve is judged against its own class: an exact drift's round-off-level points would
    # rule out refining every splitting without it.
    refine(curves, LEVELS,
           lambda c, N: _point(ctx, y0, periods, c["method"], c["compensated"], N, refined=True),
           generic_only=lambda c: not _exact_drift(c["method"]))

    ctx.say()
    table = []
    for c in curves:
        for p in c["points"]:
            table.append([c["label"], f"P/{p['N']}" + (" *" if p["refined"] else ""), fmt_s(p["seconds"]),
                          f"{p['spread']:.0%}", str(p["repeats"]), fmt_e(p["error"])])
    ctx.table(["keplerfast", "dt", "time", "spread", "reps", "max|dE/E|"], table)
    ctx.say("  (* = refined point: N interpolated to just reach a reported level)")

    # peers
    ctx.say()
    heyoka: dict[float, dict] = {}
    hcurve = {"label": "heyoka batch", "kind": "heyoka", "points": []}
    for tol in HEYOKA_TOLS:
        m = ctx.peer("heyoka-batch", y0, periods * 1000, PERIOD / 1000, tol=tol, repeats=3, warmup=1,
                     label=f"heyoka tol {tol:g}")
        if m is None:
            break
        p = {"tol": tol, "seconds": m.seconds, "seconds_min": m.seconds_min, "spread": m.spread,
             "repeats": m.repeats, "error": m.final_energy_error, "error_kind": "final",
             "taylor_steps_median": m.info.get("taylor_steps_median"), "order": m.info.get("order"),
             "jit_seconds": m.info.get("jit_seconds")}
        heyoka[tol] = p
        hcurve["points"].append(p)
    if hcurve["points"]:
        curves.append(hcurve)
    scurve = {"label": f"scipy DOP853 ({SCIPY_ORBITS} orbits, time x{n // SCIPY_ORBITS})", "kind": "scipy",
              "points": []}
    for rtol, atol in SCIPY_TOLS:
        m = ctx.peer("scipy-dop853", y0[:SCIPY_ORBITS], periods * 1000, PERIOD / 1000, rtol=rtol, atol=atol,
                     repeats=1, warmup=0, scale=n / SCIPY_ORBITS, label=f"DOP853 rtol {rtol:g}")
        if m is None:
            break
        scurve["points"].append({"rtol": rtol, "atol": atol, "seconds": m.seconds, "spread": m.spread,
                                 "repeats": m.repeats, "error": m.final_energy_error, "error_kind": "final",
                                 "scaled_from_orbits": SCIPY_ORBITS, "nfev": m.info.get("nfev")})
    if scurve["points"]:
        curves.append(scurve)
    ptable = []
    for p in hcurve["points"]:
        ptable.append([f"heyoka batch tol {p['tol']:g}", fmt_s(p["seconds"]), f"{p['spread']:.0%}",
                       str(p["repeats"]), fmt_e(p["error"]),
                       f"order {p['order']}, {p['taylor_steps_median'] or 0:g} steps/orbit"])
    for p in scurve["points"]:
        ptable.append([f"scipy DOP853 rtol {p['rtol']:g}", fmt_s(p["seconds"]), f"{p['spread']:.0%}",
                       str(p["repeats"]), fmt_e(p["error"]),
                       f"{SCIPY_ORBITS} orbits stacked, time x{n // SCIPY_ORBITS}"])
    if ptable:
        ctx.table(["peer (1 thread)", "time", "spread", "reps", "final |dE/E|", "notes"], ptable)
        ctx.say("  (peers' error is the FINAL energy error, max over orbits; keplerfast's is the max "
                "over every step, a stricter measure)")

    # summary and targets
    ctx.say()
    summary = {}
    rows = []
    for level in LEVELS:
        b = _best(curves, level)
        summary[f"{level:g}"] = None if b is None else {
            "config": b[0]["label"], "N": b[1]["N"], "seconds": b[1]["seconds"], "error": b[1]["error"]}
        h_lo, h_hi = heyoka.get(1e-9), heyoka.get(1e-15)
        rows.append([f"≤ {level:g}", "none reached" if b is None else f"{b[0]['label']} at P/{b[1]['N']}",
                     "-" if b is None else fmt_s(b[1]["seconds"]), "-" if b is None else fmt_e(b[1]["error"]),
                     "-" if h_lo is None else fmt_s(h_lo["seconds"]),
                     "-" if h_hi is None else fmt_s(h_hi["seconds"]),
                     "-" if b is None or h_lo is None else f"{b[1]['seconds'] / h_lo['seconds']:.2f}",
                     "-" if b is None or h_hi is None else f"{b[1]['seconds'] / h_hi['seconds']:.2f}"])
        g = _best(curves, level, generic_only=True)
        if g is not None and b is not None and g[0] is not b[0]:
            summary[f"{level:g}"]["generic"] = {"config": g[0]["label"], "N": g[1]["N"],
                                                "seconds": g[1]["seconds"], "error": g[1]["error"]}
            rows.append(["  (no Kepler solver)", f"{g[0]['label']} at P/{g[1]['N']}", fmt_s(g[1]["seconds"]),
                         fmt_e(g[1]["error"]), "", "",
                         "-" if h_lo is None else f"{g[1]['seconds'] / h_lo['seconds']:.2f}",
                         "-" if h_hi is None else f"{g[1]['seconds'] / h_hi['seconds']:.2f}"])
    ctx.table(["level", "fastest keplerfast", "time", "its error", "heyoka 1e-9", "heyoka 1e-15",
               "kf/hy 1e-9", "kf/hy 1e-15"], rows)
    if any(_exact_drift(c.get("method", "")) for c in curves if c["kind"] == "keplerfast"):
        ctx.say("  (kepler, wh*: exact Kepler drift, exact to round-off for this unperturbed problem at "
                "any dt; the \"no Kepler solver\" rows give the fastest splitting method without it)")
    ctx.say("  (kf/hy = keplerfast time / heyoka time: < 1 means keplerfast is faster)")
    # head-to-head: the two fastest candidates of each level against heyoka at the target's
    # tolerance, re-timed in interleaved rounds (a slow phase of the machine hits all alike)
    targets = []
    ctx.say()

    def kf_maker(c, p):
        def timed():
            m = ctx.time_kf(y0, PERIOD / p["N"], periods * p["N"], method=c["method"], threads=1,
                            compensated=c["compensated"], monitor=False, label=f"{c['label']} P/{p['N']}")
            m.max_energy_error = p["error"]   # of the same trajectory, from the sweep
            return m
        return timed

    for level, tol, factor in ((1e-12, 1e-15, 2.0), (1e-8, 1e-9, 4.0)):
        targets.append(head_to_head(
            ctx, kf_maker, y0, periods, curves, level, tol, speedup=True, limit=factor, heyoka_ran=tol in heyoka,
            text=f"energy error ≤ {level:g} at least {factor:g}× faster than heyoka at tol {tol:g}"))
    # The same without a Kepler solver (what a problem without an exact drift can expect).
    generic = [c for c in curves if c["kind"] == "keplerfast" and not _exact_drift(c["method"])]
    for level, tol, limit in ((1e-12, 1e-15, 0.5), (1e-8, 1e-9, 0.25)):
        targets.append(head_to_head(
            ctx, kf_maker, y0, periods, generic, level, tol, speedup=False, limit=limit, heyoka_ran=tol in heyoka,
            text=f"no Kepler solver: energy error ≤ {level:g} in ≤ {limit:g}× heyoka's time at tol {tol:g}",
            heading="no Kepler solver, "))
    return {"n": n, "periods": periods, "threads": 1, "curves": curves, "summary": summary,
            "targets": targets, "levels": list(LEVELS)}


def head_to_head(ctx: Context, kf_maker: Any, y0: Any, periods: int, curves: list[dict], level: float,
                 tol: float, speedup: bool, limit: float, text: str, heading: str = "",
                 heyoka_ran: bool = True) -> dict[str, Any]:
    """The two fastest curves of `curves` reaching `level` against heyoka at `tol`, re-timed
    in interleaved rounds; the target is heyoka's time ÷ keplerfast's (`speedup`, at least
    `limit`) or keplerfast's ÷ heyoka's (at most `limit`). `heyoka_ran`: heyoka ran at `tol`
    in the sweep (else it is not installed, and nothing is re-timed)."""
    direction = "higher" if speedup else "lower"
    cands = _candidates(curves, level, 2)

    def heyoka_run():
        return ctx.peer("heyoka-batch", y0, periods * 1000, PERIOD / 1000, tol=tol, label=f"heyoka tol {tol:g}")

    if not heyoka_ran:
        return ctx.target(text, None, limit, direction, why_missing="heyoka unavailable")
    if not cands:
        return ctx.target(text, None, limit, direction, why_missing="no keplerfast configuration reached it")
    got = ctx.interleave([kf_maker(c, p) for c, p in cands] + [heyoka_run])
    hm = got[-1]
    if hm is None:
        return ctx.target(text, None, limit, direction, why_missing="heyoka unavailable")
    kms = [m for m in got[:-1] if m is not None and m.max_energy_error is not None and m.max_energy_error <= level]
    if not kms:
        return ctx.target(text, None, limit, direction, why_missing="head-to-head re-run failed")
    km = min(kms, key=lambda m: m.seconds)
    ctx.say(f"  head-to-head, {heading}≤ {level:g}: " + ", ".join(
        f"{m.label} {fmt_s(m.seconds)} ({m.repeats} reps, spread {m.spread:.0%})" for m in got[:-1] if m)
        + f"; heyoka tol {tol:g} {fmt_s(hm.seconds)} ({hm.repeats} reps, spread {hm.spread:.0%}, "
        f"final error {hm.final_energy_error:.1e})")
    against = f"{km.label} {fmt_s(km.seconds)} (max error {km.max_energy_error:.1e}) vs heyoka {fmt_s(hm.seconds)}"
    if speedup:
        value, shown, ratio_of = hm.seconds / km.seconds, f"{against}: {faster(hm.seconds / km.seconds)}", (hm, km)
    else:
        ratio = km.seconds / hm.seconds
        value, shown, ratio_of = ratio, f"{against}: {ratio:.2f}×, {faster(1 / ratio)}", (km, hm)
    t = ctx.target(text, value, limit, direction, shown=shown, of=[km, hm], ratio_of=ratio_of)
    t["keplerfast"] = km
    t["heyoka"] = hm
    return t

def refine(curves: list[dict], levels: Any, measure: Any, generic_only: Any = lambda c: False) -> None:
    """Add to each keplerfast curve that crosses a level between two grid points the point
    at the N a power law through them puts just past the level (`measure(curve, N)` makes
    it), unless the curve is already over 2.5x slower there than the fastest point of its
    class (`generic_only(curve)`: of the methods without an exact drift) at that level."""
    for level in levels:
        for c in curves:
            if c["kind"] != "keplerfast":
                continue
            best = _best(curves, level, generic_only=generic_only(c))
            pts = sorted(c["points"], key=lambda p: p["N"])
            for lo, hi in zip(pts, pts[1:]):
                if lo["error"] > level >= hi["error"] and lo["error"] > 0 and hi["error"] > 0:
                    if best is not None and hi["seconds"] > 2.5 * best[1]["seconds"]:
                        break
                    slope = math.log(lo["error"] / hi["error"]) / math.log(hi["N"] / lo["N"])
                    if slope <= 0:
                        break
                    n_star = lo["N"] * (lo["error"] / level) ** (1.0 / slope)
                    N = int(math.ceil(n_star * 1.08 / 5.0) * 5)
                    if lo["N"] < N < hi["N"] and all(p["N"] != N for p in pts):
                        try:
                            c["points"].append(measure(c, N))
                        except Exception:  # a failed refinement leaves the grid points
                            pass
                        c["points"].sort(key=lambda p: p["N"])
                    break


def _candidates(curves: list[dict], level: float, k: int) -> list[tuple[dict, dict]]:
    """The fastest point reaching `level` of each of the k fastest curves."""
    per_curve = []
    for c in curves:
        if c["kind"] != "keplerfast":
            continue
        ok = [p for p in c["points"] if p["error"] is not None and math.isfinite(p["error"])
              and p["error"] <= level and p.get("orbits_not_ok", 0) == 0]
        if ok:
            per_curve.append((c, min(ok, key=lambda p: p["seconds"])))
    per_curve.sort(key=lambda cp: cp[1]["seconds"])
    return per_curve[:k]


def _best(curves: list[dict], level: float, generic_only: bool = False):
    """(curve, point) of the fastest keplerfast point with error <= level, or None;
    generic_only leaves out the methods with an exact Kepler drift."""
    best = None
    for c in curves:
        if c["kind"] != "keplerfast" or (generic_only and _exact_drift(c["method"])):
            continue
        for p in c["points"]:
            e = p["error"]
            if e is not None and math.isfinite(e) and e <= level and p.get("orbits_not_ok", 0) == 0:
                if best is None or p["seconds"] < best[1]["seconds"]:
                    best = (c, p)
    return best


def plot(result: dict[str, Any], path) -> str:
    """work_precision.png: wall time vs max relative energy error, log-log, one curve each."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(10, 6.5))
    methods = [c["method"] for c in result["curves"] if c["kind"] == "keplerfast"]
    methods = list(dict.fromkeys(methods))
    cmap = plt.get_cmap("tab10" if len(methods) <= 10 else "tab20")
    colour = {m: cmap(i % cmap.N) for i, m in enumerate(methods)}
    draw_curves(ax, result["curves"], colour, result.get("levels", LEVELS))
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel(f"wall time [s] for {result['n']} orbits × {result['periods']} periods, 1 thread")
    ax.set_ylabel("max relative energy error |ΔE/E|")
    ax.set_title("work-precision, Kepler e = 0.5 (keplerfast: solid = compensated, dashed = plain; "
                 "max over every step)", fontsize=9)
    ax.plot([], [], "--x", color="0.4", label="(dashed: the same method, plain)")
    ax.grid(True, which="both", alpha=0.25)
    ax.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.01, 0.5))
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return str(path)


def draw_curves(ax: Any, curves: list[dict[str, Any]], colour: dict[str, Any], levels: Any) -> None:
    """One work-precision chart's curves: keplerfast's methods (solid: compensated, dashed:
    plain) along their dt sweeps, heyoka's tolerances annotated, the other peers in grey,
    and the target error levels as dotted lines."""
    for c in curves:
        pts = [p for p in c["points"] if p["error"] is not None and p["error"] > 0]
        if not pts:
            continue
        if c["kind"] == "keplerfast":
            pts.sort(key=lambda p: p["N"])     # along the dt sweep (noise can reorder times)
        x = [p["seconds"] for p in pts]
        y = [p["error"] for p in pts]
        if c["kind"] == "keplerfast":
            ax.plot(x, y, "-o" if c["compensated"] else "--x", color=colour[c["method"]], ms=4, lw=1.2,
                    label=c["label"] if c["compensated"] else None, alpha=1.0 if c["compensated"] else 0.7)
        elif c["kind"] == "heyoka":
            ax.plot(x, y, "-s", color="black", ms=6, lw=2, label="heyoka batch (final error)")
            for p in pts:
                ax.annotate(f"tol {p['tol']:g}", (p["seconds"], p["error"]), textcoords="offset points",
                            xytext=(5, 4), fontsize=8)
        else:
            ax.plot(x, y, "-^", color="grey", ms=6, lw=1.5, label=c["label"] + " (final error)")
    for level in levels:
        ax.axhline(level, color="red", lw=0.6, ls=":")
