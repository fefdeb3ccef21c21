"""`work_precision_pendulums`: wall time against the energy error reached on the simple
and the spherical pendulum at large amplitude, every keplerfast method vs heyoka/DOP853.

l = g = m = 1 (small-angle period P = 2π). 1000 pendulums (quick: 50) over 1000 P
(quick: 20), 1 thread for everyone; KEPLERFAST_BENCH_PENDULUMS="n,periods" overrides
the size, KEPLERFAST_BENCH_METHODS="m1,m2,..." the methods swept. Simple pendulum: θ0 uniform in [2.0, 2.8] rad (115° to 160°), at rest.
Spherical pendulum: θ0 uniform in [1.8, 2.4] rad, φ0 random, θ̇0 = 0, φ̇0 = 0.6 (the bob
rises above the horizontal and swings round; p_φ ≠ 0 keeps it off the poles).

keplerfast: every method of the system but rk4, plain and compensated, at dt = P/N on a
doubling grid; the time is that of kf.integrate(monitor=False) (median of repeats), the
error the max over pendulums and over EVERY step of |ΔE/E| from one more run of the
same configuration with monitor=True (the monitor changes no bit of the trajectory).
heyoka (tol 1e-9, 1e-12, 1e-15) and DOP853 (10 pendulums stacked, time scaled): their
final energy error, which can only understate their peak error. The targets: the
fastest configuration reaching 1e-12 within 0.5× heyoka's time at tol 1e-15, and 1e-8
within 0.25× heyoka at tol 1e-9, judged on an interleaved head-to-head re-run.
"""

from __future__ import annotations

import math
import os
from typing import Any

import numpy as np

import keplerfast as kf
from peers import pendulum_peers as pp
from peers.timing import measure

from . import register
from .accuracy import _best, _candidates, chosen_methods, draw_curves
from .common import Context, Meas, faster, fmt_e, fmt_s, timed

PERIOD = 2.0 * math.pi
GRID = (12, 25, 50, 100, 200, 400, 800, 1600)
LEVELS = (1e-8, 1e-12)
HEYOKA_TOLS = (1e-9, 1e-12, 1e-15)
SCIPY_TOLS = ((1e-9, 1e-12), (1e-12, 1e-15))
SCIPY_STATES = 10
STOP_ERROR = 1e-14


def _size(quick: bool) -> tuple[int, int]:
    env = os.environ.get("KEPLERFAST_BENCH_PENDULUMS")
    if env:
        n, periods = (int(v) for v in env.split(","))
        return n, periods
    return (50, 20) if quick else (1000, 1000)


def problems(n: int, seed: int = 7) -> dict[str, tuple[kf.System, np.ndarray]]:
    rng = np.random.default_rng(seed)
    simple = np.stack([rng.uniform(2.0, 2.8, n), np.zeros(n)], axis=1)
    spherical = np.stack([rng.uniform(1.8, 2.4, n), rng.uniform(0, 2 * math.pi, n), np.zeros(n),
                          np.full(n, 0.6)], axis=1)
    return {"simple": (kf.SimplePendulum(length=1.0, g=1.0), simple),
            "spherical": (kf.SphericalPendulum(length=1.0, g=1.0), spherical)}


def _time(system, y0, method: str, comp: bool, N: int, periods: int, *, repeats: int | None,
          label: str | None = None, error: float | None = None) -> Meas:
    steps = periods * N

    def call():
        return kf.integrate(system, y0, PERIOD / N, steps, method=method, threads=1, compensated=comp)

    if repeats is None:
        t0, _ = measure(call, repeats=1, warmup=0)
        repeats = 1 if t0.median > 2.0 else 3
    timing, traj = measure(call, repeats=repeats, warmup=0)
    if error is None:
        mon = kf.integrate(system, y0, PERIOD / N, steps, method=method, threads=1, compensated=comp,
                           monitor=True)
        error = float(np.nanmax(mon.max_energy_error))
        bad = int(np.sum(np.asarray(mon.status) != "ok"))
    else:
        bad = 0
    kind = "compensated" if comp else "plain"
    return Meas(label=label or f"{method} {kind}", code="keplerfast", n=len(y0), steps=steps, dt=PERIOD / N,
                **timed(timing), final_energy_error=float("nan"),
                max_energy_error=error, threads=1,
                info={"method": method, "compensated": comp, "N": N, "orbits_not_ok": bad})


def _peer_meas(res, label: str, scale: float = 1.0) -> Meas:
    t = res.timing
    return Meas(label=label, code=res.name, n=int(res.n * scale), steps=1, dt=res.dt, **timed(t, scale),
                final_energy_error=res.max_abs_energy_error,
                threads=1, info=dict(res.info))


def _sweep(ctx: Context, kind: str, system, y0, periods: int) -> dict[str, Any]:
    cap = 2.0 if ctx.quick else 40.0
    methods = chosen_methods([m for m in system.methods if m != "rk4"])
    curves: list[dict[str, Any]] = []
    for method in methods:
        for comp in (False, True):
            pts: list[dict] = []
            for N in GRID:
                if pts and pts[-1]["seconds"] * N / pts[-1]["N"] > cap:
                    break
                m = _time(system, y0, method, comp, N, periods, repeats=1 if ctx.quick else None)
                e = m.max_energy_error
                pts.append({"N": N, "dt": PERIOD / N, "steps": periods * N, "seconds": m.seconds,
                            "spread": m.spread, "repeats": m.repeats, "error": e,
                            "orbits_not_ok": m.info["orbits_not_ok"]})
                if e is None or not math.isfinite(e) or e <= STOP_ERROR:
                    break
                if len(pts) >= 2 and e < 1e-9 and e > pts[-2]["error"] / 1.5:
                    break
            curves.append({"label": f"{method} {'compensated' if comp else 'plain'}", "kind": "keplerfast",
                           "method": method, "compensated": comp, "points": pts})
    rows = [[c["label"], f"P/{p['N']}", fmt_s(p["seconds"]), str(p["repeats"]), fmt_e(p["error"])]
            for c in curves for p in c["points"]]
    ctx.table([f"keplerfast ({kind})", "dt", "time", "reps", "max|dE/E|"], rows)

    heyoka: dict[float, Meas] = {}
    hcurve = {"label": "heyoka batch", "kind": "heyoka", "points": []}
    scurve = {"label": f"scipy DOP853 ({SCIPY_STATES} stacked, time x{len(y0) // SCIPY_STATES})",
              "kind": "scipy", "points": []}
    t_end = periods * PERIOD
    if pp.heyoka_available() is None:
        for tol in HEYOKA_TOLS:
            m = _peer_meas(pp.heyoka(kind, y0, t_end, tol=tol, repeats=1 if ctx.quick else 3),
                           f"heyoka tol {tol:g}")
            heyoka[tol] = m
            hcurve["points"].append({"tol": tol, "seconds": m.seconds, "spread": m.spread,
                                     "repeats": m.repeats, "error": m.final_energy_error,
                                     "error_kind": "final", "order": m.info.get("order")})
        curves.append(hcurve)
    else:
        ctx.say(f"  (skipped heyoka: {pp.heyoka_available()})")
    if pp.scipy_available() is None:
        for rtol, atol in SCIPY_TOLS:
            res = pp.dop853(kind, y0[:SCIPY_STATES], t_end, rtol=rtol, atol=atol)
            m = _peer_meas(res, f"DOP853 rtol {rtol:g}", scale=len(y0) / SCIPY_STATES)
            scurve["points"].append({"rtol": rtol, "atol": atol, "seconds": m.seconds, "spread": m.spread,
                                     "repeats": m.repeats, "error": m.final_energy_error, "error_kind": "final",
                                     "nfev": m.info.get("nfev")})
        curves.append(scurve)
    ptable = [[f"heyoka tol {p['tol']:g}", fmt_s(p["seconds"]), fmt_e(p["error"]), f"order {p['order']}"]
              for p in hcurve["points"]]
    ptable += [[f"DOP853 rtol {p['rtol']:g}", fmt_s(p["seconds"]), fmt_e(p["error"]), f"nfev {p['nfev']}"]
               for p in scurve["points"]]
    if ptable:
        ctx.table([f"peer ({kind}, 1 thread)", "time", "final |dE/E|", "notes"], ptable)

    rows, summary = [], {}
    for level in LEVELS:
        b = _best(curves, level)
        summary[f"{level:g}"] = None if b is None else {"config": b[0]["label"], "N": b[1]["N"],
                                                         "seconds": b[1]["seconds"], "error": b[1]["error"]}
        h_lo, h_hi = heyoka.get(1e-9), heyoka.get(1e-15)
        rows.append([f"≤ {level:g}", "none reached" if b is None else f"{b[0]['label']} at P/{b[1]['N']}",
                     "-" if b is None else fmt_s(b[1]["seconds"]), "-" if b is None else fmt_e(b[1]["error"]),
                     "-" if b is None or h_lo is None else f"{b[1]['seconds'] / h_lo.seconds:.2f}",
                     "-" if b is None or h_hi is None else f"{b[1]['seconds'] / h_hi.seconds:.2f}"])
    ctx.table(["level", "fastest keplerfast", "time", "its error", "kf/hy 1e-9", "kf/hy 1e-15"], rows)

    targets = []
    for level, tol, limit in ((1e-12, 1e-15, 0.5), (1e-8, 1e-9, 0.25)):
        text = f"{kind} pendulum: energy error ≤ {level:g} in ≤ {limit:g}× heyoka's time at tol {tol:g}"
        cands = _candidates(curves, level, 2)
        if not cands or tol not in heyoka:
            targets.append(ctx.target(text, None, limit, "lower",
                                      why_missing="heyoka unavailable" if tol not in heyoka
                                      else "no keplerfast configuration reached it"))
            continue

        def kf_maker(c, p):
            return lambda: _time(system, y0, c["method"], c["compensated"], p["N"], periods, repeats=1,
                                 label=f"{c['label']} P/{p['N']}", error=p["error"])

        makers = [kf_maker(c, p) for c, p in cands]
        makers.append(lambda: _peer_meas(pp.heyoka(kind, y0, t_end, tol=tol, repeats=1, warmup=0),
                                         f"heyoka tol {tol:g}"))
        got = ctx.interleave(makers)
        hm, kms = got[-1], [m for m in got[:-1] if m is not None]
        km = min(kms, key=lambda m: m.seconds)
        ratio = km.seconds / hm.seconds
        ctx.say(f"  head-to-head ≤ {level:g}: " + ", ".join(f"{m.label} {fmt_s(m.seconds)}" for m in kms)
                + f"; heyoka tol {tol:g} {fmt_s(hm.seconds)} (final error {hm.final_energy_error:.1e})")
        t = ctx.target(text, ratio, limit, "lower",
                       shown=f"{km.label} {fmt_s(km.seconds)} (max error {km.max_energy_error:.1e}) vs heyoka "
                             f"{fmt_s(hm.seconds)}: {ratio:.2f}×, {faster(1 / ratio)}", of=[km, hm],
                       ratio_of=(km, hm))
        targets.append(t)
    return {"curves": curves, "summary": summary, "targets": targets}


@register("work_precision_pendulums",
          "wall time vs max energy error, simple and spherical pendulum: every method vs heyoka/DOP853",
          order=31)
def work_precision_pendulums(ctx: Context) -> dict[str, Any]:
    n, periods = _size(ctx.quick)
    ctx.say(f"{n} pendulums x {periods} small-angle periods, large amplitude, 1 thread; keplerfast at "
            "dt = P/N, time without the monitor, error = max over pendulums and every step of |dE/E|")
    out: dict[str, Any] = {"n": n, "periods": periods, "levels": list(LEVELS), "targets": []}
    for kind, (system, y0) in problems(n).items():
        ctx.say()
        ctx.say(f"[{kind} pendulum]")
        r = _sweep(ctx, kind, system, y0, periods)
        out[kind] = r
        out["targets"] += r["targets"]
    return out


def plot(result: dict[str, Any], path) -> str:
    """work_precision_pendulums.png: one log-log panel per pendulum."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    kinds = [k for k in ("simple", "spherical") if k in result]
    fig, axes = plt.subplots(1, len(kinds), figsize=(15, 6.5), squeeze=False)
    for ax, kind in zip(axes[0], kinds):
        curves = result[kind]["curves"]
        methods = list(dict.fromkeys(c["method"] for c in curves if c["kind"] == "keplerfast"))
        cmap = plt.get_cmap("tab20")
        colour = {m: cmap(i % cmap.N) for i, m in enumerate(methods)}
        draw_curves(ax, curves, colour, result.get("levels", LEVELS))
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel(f"wall time [s], {result['n']} pendulums × {result['periods']} periods, 1 thread")
        ax.set_ylabel("max relative energy error |ΔE/E|")
        ax.set_title(f"{kind} pendulum, large amplitude (solid: compensated, dashed: plain)", fontsize=9)
        ax.grid(True, which="both", alpha=0.25)
        ax.legend(fontsize=6, ncol=2)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return str(path)
