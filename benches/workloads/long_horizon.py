"""Long-horizon accuracy: round-off growth and the eccentric-orbit workhorse.

`brouwer`: the relative energy error of 32 orbits (e = 0.1 … 0.5, random orientation and
phase, a = 1, GM = 1) after N steps, N = 10^4 … 10^8 (quick: … 10^6; standalone --full:
… 10^9; `--max-exponent` sets it), on half-decade checkpoints of one run per configuration:
  * method="kepler" (the exact Kepler flow per step: no truncation error at all, only
    round-off) at dt = P/(50 e), a step incommensurate with the period (a rational one
    would bring every orbit back to the same phases, and its round-off with it);
  * method="kahanli8" at dt = P/500, a step at which its truncation error in the energy
    (~3e-16 RMS) is already below round-off;
each compensated (Kahan summation in every update, the default) and plain; and REBOUND
WHFast (the orbits as test particles of one simulation) at the kepler step. It prints the
RMS over the orbits of (E − E0)/|E0| at each N and the exponent of a least-squares power
law through them: Brouwer's law, a random walk, is N^0.5; a biased round-off grows like N.

`logh`: one orbit at e = 0.99 (a = 1, starting at apocentre) over 1000 periods, every
method at 1000 force evaluations per period (equal cost): logh (1 per step, at ds = S/1000
where S = GM P/a is the orbit's length in the transformed time), logh4 and yoshida4 (3 per
step), leapfrog (1 per step); the exact-drift "kepler" at P/1000 for reference (its cost is
a Kepler solve per step, not a force evaluation); REBOUND WHFast at P/1000 and IAS15
(adaptive, epsilon 1e-9) where REBOUND is installed. Error: keplerfast's running maximum
over every step (monitor=True) and the final one; REBOUND's final one.

    python benches/workloads/long_horizon.py [--quick | --full] [--only brouwer,logh]

(or through benches/run.py, which stores the returned dicts in bench.json).
"""

from __future__ import annotations

import math
import os
import sys
import time
from typing import Any

import numpy as np

if __name__ == "__main__":  # standalone: make `peers` and `workloads` importable
    sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import keplerfast as kf  # noqa: E402
from peers import PERIOD, make_orbits  # noqa: E402
from workloads import register  # noqa: E402
from workloads.common import Context, fmt_e, fmt_s  # noqa: E402

BROUWER_ORBITS = 32
BROUWER_ECCENTRICITIES = (0.1, 0.5)
#: (method, steps per period): the exact drift at an incommensurate step (50 e), and a
#: small-step eighth-order splitting whose truncation error is below round-off.
BROUWER_METHODS = (("kepler", 50 * math.e), ("kahanli8", 500))

LOGH_E = 0.99
LOGH_PERIODS = 1000
LOGH_FORCES_PER_PERIOD = 1000


def brouwer_orbits() -> np.ndarray:
    """32 orbits, e evenly spread over 0.1 … 0.5, each its own random orientation and phase."""
    es = np.linspace(*BROUWER_ECCENTRICITIES, BROUWER_ORBITS)
    return np.concatenate([make_orbits(1, e=float(e), seed=1000 + i) for i, e in enumerate(es)])


def checkpoints(max_exponent: int) -> list[int]:
    """N = 10^4, 10^4.5, …, 10^max_exponent (rounded to integers)."""
    return [int(round(10 ** (k / 2))) for k in range(8, 2 * max_exponent + 1)]


def power_law_exponent(n: list[int], err: list[float]) -> float:
    """The slope of log(err) against log(N), least squares."""
    return float(np.polyfit(np.log(n), np.log(err), 1)[0])


def _rms_energy_error(system: kf.Kepler, e0: np.ndarray, y: np.ndarray) -> float:
    de = (system.energy(y) - e0) / np.abs(e0)
    return float(np.sqrt(np.mean(de**2)))


def _rebound_brouwer(y0: np.ndarray, dt: float, ns: list[int], e0: np.ndarray) -> dict[str, Any] | None:
    """REBOUND WHFast, the orbits as test particles, on the same checkpoints."""
    from peers import rebound_peer

    if rebound_peer.available() is not None:
        return None
    sim = rebound_peer.whfast_testparticle_sim(y0, dt)
    errors = []
    t0 = time.perf_counter()
    done = 0
    for n in ns:
        sim.steps(n - done)
        done = n
        errors.append(_rms_energy_error(kf.Kepler(1.0), e0, rebound_peer.testparticle_states(sim)))
    return {"method": "REBOUND WHFast", "dt": dt, "compensated": None, "N": ns, "rms_energy_error": errors,
            "exponent": power_law_exponent(ns, errors), "seconds": time.perf_counter() - t0}


def brouwer(ctx: Context, full: bool = False, max_exponent: int | None = None) -> dict[str, Any]:
    """Energy error against N for the exact Kepler drift, REBOUND WHFast and a small-step splitting."""
    if max_exponent is None:
        max_exponent = 6 if ctx.quick else (9 if full else 8)
    ns = checkpoints(max_exponent)
    y0 = brouwer_orbits()
    system = kf.Kepler(1.0)
    e0 = system.energy(y0)
    threads = max(ctx.threads)
    ctx.say(f"  {BROUWER_ORBITS} orbits, e = {BROUWER_ECCENTRICITIES[0]} … {BROUWER_ECCENTRICITIES[1]}, "
            f"N up to 10^{max_exponent}, {threads} thread(s); RMS over the orbits of (E − E0)/|E0|")
    runs = []
    for method, per_period in BROUWER_METHODS:
        for compensated in (True, False):
            sim = kf.Simulation(system, y0, PERIOD / per_period, method, compensated=compensated)
            errors = []
            t0 = time.perf_counter()
            for n in ns:
                sim.step(n - sim.steps_done, threads=threads)
                errors.append(_rms_energy_error(system, e0, sim.state))
            seconds = time.perf_counter() - t0
            runs.append({
                "method": method, "dt": PERIOD / per_period, "compensated": compensated,
                "N": ns, "rms_energy_error": errors, "exponent": power_law_exponent(ns, errors),
                "seconds": seconds,
            })
    whfast = _rebound_brouwer(y0, PERIOD / BROUWER_METHODS[0][1], ns, e0)
    if whfast is None:
        ctx.say("  (skipped REBOUND WHFast: rebound is not installed)")
    else:
        runs.append(whfast)
    label = {True: " comp", False: " plain", None: ""}
    columns = ["N"] + [f"{r['method']}{label[r['compensated']]}" for r in runs]
    rows = [[f"{n:.1e}"] + [fmt_e(r["rms_energy_error"][i]) for r in runs] for i, n in enumerate(ns)]
    rows.append(["exponent"] + [f"{r['exponent']:.2f}" for r in runs])
    rows.append(["wall"] + [fmt_s(r["seconds"]) for r in runs])
    ctx.table(columns, rows)
    targets = []
    for r in runs:
        if r["compensated"]:
            targets.append(ctx.target(
                f"{r['method']} compensated: round-off follows Brouwer's law, |exponent − 0.5| ≤ 0.15",
                value=abs(r["exponent"] - 0.5), limit=0.15, shown=f"exponent {r['exponent']:.2f}"))
    kepler_comp = next(r for r in runs if r["method"] == "kepler" and r["compensated"])
    kahan_comp = next(r for r in runs if r["method"] == "kahanli8" and r["compensated"])
    targets.append(ctx.target(f"kepler compensated: exponent ≤ 0.55 from 10^4 to 10^{max_exponent} steps",
                              value=kepler_comp["exponent"], limit=0.55, shown=f"{kepler_comp['exponent']:.2f}"))
    prefactor = kepler_comp["rms_energy_error"][-1] / kahan_comp["rms_energy_error"][-1]
    targets.append(ctx.target("kepler compensated: RMS error within 3× of kahanli8 compensated at P/500",
                              value=prefactor, limit=3.0, shown=f"{prefactor:.2f}×"))
    for method, _ in BROUWER_METHODS:
        comp, plain = (next(r for r in runs if r["method"] == method and r["compensated"] is c) for c in (True, False))
        ratio = comp["rms_energy_error"][-1] / plain["rms_energy_error"][-1]
        targets.append(ctx.target(
            f"{method}: compensated summation lowers the error at N = {ns[-1]:.0e} (compensated/plain < 1)",
            value=ratio, limit=1.0, shown=f"{ratio:.2g}"))
    return {"orbits": BROUWER_ORBITS, "eccentricities": list(BROUWER_ECCENTRICITIES), "threads": threads,
            "max_exponent": max_exponent, "runs": runs, "targets": targets}


#: (method, steps per period) of the bias measurement: integrator-sized drift steps, not
#: a whole fraction of the period (at P/10 every orbit would come back to the same ten
#: phases, and a step's error, a function of its phase, would add up like a bias).
BIAS_METHODS = (("kepler", 137.3), ("kepler", 10.37))


def _energy_ld(y: np.ndarray) -> np.ndarray:
    """The Kepler energy (GM = 1) of states `(n, 6)` in long double: its own rounding
    (~1e-19) is far below a step's error, so differences of it are the steps' errors."""
    y = np.asarray(y, dtype=np.longdouble)
    return 0.5 * np.sum(y[:, 3:6] ** 2, axis=1) - 1.0 / np.sqrt(np.sum(y[:, :3] ** 2, axis=1))


def _state_with_compensation(sim: kf.Simulation) -> np.ndarray:
    """Each orbit's state plus its compensation term (zero when plain), in long double:
    the state a compensated run carries. Read from the engine's snapshot, whose records
    start with the state and the compensation (`dim` values each) after a short header."""
    snap = np.asarray(sim._engine.snapshot())
    n = sim.n
    for header in (2, 1):  # the header held only the step count in older layouts
        record, rest = divmod(snap.size - header, n)
        if rest == 0 and (record - 10) % 4 == 0 and (record - 10) // 4 >= 6:
            break
    else:
        raise RuntimeError("unknown engine snapshot layout")
    recs = snap[header:].reshape(n, record)
    width = (record - 10) // 4
    return recs[:, :6].astype(np.longdouble) + recs[:, width:width + 6].astype(np.longdouble)


def bias(ctx: Context, steps: int | None = None) -> dict[str, Any]:
    """Per-step signed energy error: its mean over N steps against its spread (a bias)."""
    n_steps = steps or (10**5 if ctx.quick else 10**6)
    spread_steps = 200 if ctx.quick else 1000
    y0 = brouwer_orbits()
    system = kf.Kepler(1.0)
    ctx.say(f"  {BROUWER_ORBITS} orbits, e = {BROUWER_ECCENTRICITIES[0]} … {BROUWER_ECCENTRICITIES[1]}; per-step "
            f"relative energy error δ_k (state + compensation, energy in long double): spread σ = std of δ_k over "
            f"the first {spread_steps} steps, mean m = ΣΔE/(N |E0|) over N = {n_steps:.0e} steps; without a bias "
            f"z = m √N / σ is O(1), a bias makes it grow as √N")
    runs, rows = [], []
    for method, per_period in BIAS_METHODS:
        for compensated in (True, False):
            sim = kf.Simulation(system, y0, PERIOD / per_period, method, compensated=compensated)
            e0 = _energy_ld(_state_with_compensation(sim))
            energies = [e0]
            t0 = time.perf_counter()
            for _ in range(spread_steps):
                sim.step(1, threads=1)
                energies.append(_energy_ld(_state_with_compensation(sim)))
            per_step = np.diff(np.array(energies), axis=0) / np.abs(e0)
            sigma = per_step.std(axis=0).astype(float)
            sim.step(n_steps - spread_steps, threads=max(ctx.threads))
            mean = ((_energy_ld(_state_with_compensation(sim)) - e0) / (np.abs(e0) * n_steps)).astype(float)
            seconds = time.perf_counter() - t0
            z = mean * math.sqrt(n_steps) / sigma
            run = {"method": method, "dt": PERIOD / per_period, "compensated": compensated, "N": n_steps,
                   "spread": sigma.tolist(), "mean": mean.tolist(), "z": z.tolist(),
                   "mean_over_spread": float(np.mean(mean / sigma)), "rms_z": float(np.sqrt(np.mean(z**2))),
                   "seconds": seconds}
            runs.append(run)
            eps = float(np.finfo(float).eps)
            rows.append([method, f"P/{per_period:g}", "compensated" if compensated else "plain",
                         f"{np.median(sigma) / eps:.3g}", f"{run['mean_over_spread']:+.2e}",
                         f"{1 / math.sqrt(n_steps):.1e}", f"{run['rms_z']:.2f}", fmt_s(seconds)])
    ctx.table(["method", "dt", "sums", "σ / eps", "mean m/σ", "1/√N", "RMS z", "wall"], rows)
    return {"orbits": BROUWER_ORBITS, "eccentricities": list(BROUWER_ECCENTRICITIES), "runs": runs}


def logh_orbit() -> np.ndarray:
    """The e = 0.99 orbit (a = 1, GM = 1) at apocentre, in the x-y plane."""
    e = LOGH_E
    return np.array([-(1.0 + e), 0.0, 0.0, 0.0, -math.sqrt((1.0 - e) / (1.0 + e)), 0.0])


def logh(ctx: Context) -> dict[str, Any]:
    """e = 0.99 over 1000 periods at equal cost: logh vs leapfrog, yoshida4 and REBOUND."""
    y0 = logh_orbit()
    periods = LOGH_PERIODS
    forces = LOGH_FORCES_PER_PERIOD
    # The orbit's length in the transformed time: ∫ U dt = GM P ⟨1/r⟩ = GM P / a.
    s_period = PERIOD
    # (label, method, step, forces per step)
    configs = [
        ("logh", "logh", s_period / forces, 1),
        ("logh4", "logh4", 3 * s_period / forces, 3),
        ("leapfrog", "leapfrog", PERIOD / forces, 1),
        ("yoshida4", "yoshida4", 3 * PERIOD / forces, 3),
        ("kepler (exact drift)", "kepler", PERIOD / forces, 0),
    ]
    rows, results = [], []
    for label, method, dt, per_step in configs:
        steps = periods * forces // max(per_step, 1)
        m = ctx.time_kf(y0, dt, steps, method=method, compensated=True, monitor=True, label=label)
        t_end = kf.integrate(kf.Kepler(1.0), y0, dt, steps, method=method).t
        results.append({"label": label, "method": method, "dt": dt, "steps": steps, "seconds": m.seconds,
                        "max_energy_error": m.max_energy_error, "final_energy_error": m.final_energy_error,
                        "periods_reached": float(np.asarray(t_end)[-1] / PERIOD)})
        rows.append([label, steps, f"{dt:.3g}", fmt_e(m.max_energy_error), fmt_e(m.final_energy_error),
                     fmt_s(m.seconds)])
    for label, name, kw in [("REBOUND WHFast", "rebound-whfast-loop", {}),
                            ("REBOUND IAS15", "rebound-ias15", {})]:
        steps = periods * forces
        m = ctx.peer(name, y0[None, :], steps, PERIOD / forces, label=label, **kw)
        if m is None:
            continue
        results.append({"label": label, "peer": name, "dt": PERIOD / forces, "steps": steps,
                        "seconds": m.seconds, "final_energy_error": m.final_energy_error, "info": m.info})
        shown_steps = m.info.get("ias15_steps_median", steps)
        rows.append([label, int(shown_steps), f"{PERIOD / forces:.3g}" if name != "rebound-ias15" else "adaptive",
                     "-", fmt_e(m.final_energy_error), fmt_s(m.seconds)])
    ctx.say(f"  e = {LOGH_E}, {periods} periods, {forces} force evaluations per period "
            f"(logh: dt is the step in the transformed time)")
    ctx.table(["method", "steps", "dt", "max |dE/E|", "final |dE/E|", "wall"], rows)
    logh_row = results[0]
    others = {r["label"]: r["max_energy_error"] for r in results[2:4]}
    targets = [ctx.target("logh: max relative energy error over 1000 periods at e = 0.99 ≤ 1e-10",
                          value=logh_row["max_energy_error"], limit=1e-10)]
    for label, err in others.items():
        ratio = logh_row["max_energy_error"] / err
        targets.append(ctx.target(f"logh beats {label} at equal cost (error ratio < 1)", value=ratio, limit=1.0,
                                  shown=f"{ratio:.1e}"))
    return {"e": LOGH_E, "periods": periods, "forces_per_period": forces, "runs": results, "targets": targets}


register("brouwer", "energy error vs N to 10^8 steps: exact Kepler drift and kahanli8, compensated vs plain",
         order=60)(brouwer)
register("bias", "per-step energy error of the exact Kepler drift: its mean over 10^6 steps against its spread",
         order=62)(bias)
register("logh", "e = 0.99, 1000 periods at equal cost: logh vs leapfrog, yoshida4, REBOUND WHFast/IAS15",
         order=61)(logh)


def main(argv: list[str] | None = None) -> int:
    import argparse
    import json
    from pathlib import Path

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    size = ap.add_mutually_exclusive_group()
    size.add_argument("--quick", action="store_true", help="N up to 10^6 (a smoke run)")
    size.add_argument("--full", action="store_true", help="N up to 10^9 (hours)")
    ap.add_argument("--only", default="brouwer,logh", help="comma-separated: brouwer, bias, logh")
    ap.add_argument("--max-exponent", type=int, default=None, help="brouwer: N up to 10^this")
    ap.add_argument("--threads", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--out", type=Path, default=None, help="write the figures to OUT/long_horizon.json")
    args = ap.parse_args(argv)
    ctx = Context(quick=args.quick, threads=[args.threads], out=args.out or Path("."))
    wanted = [w.strip() for w in args.only.split(",") if w.strip()]
    results: dict[str, Any] = {}
    for name in wanted:
        ctx.say(f"=== {name} ===")
        if name == "brouwer":
            results[name] = brouwer(ctx, full=args.full, max_exponent=args.max_exponent)
        elif name == "logh":
            results[name] = logh(ctx)
        elif name == "bias":
            results[name] = bias(ctx)
        else:
            ap.error(f"unknown workload {name!r}")
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "long_horizon.json").write_text(json.dumps(ctx.jsonable(results), indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
