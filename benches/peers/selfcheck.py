"""Self-check of the peers: every available peer on the same problem.

1000 orbits (a = 1, e = 0.5, random orientation and phase, gm = 1), 1000 steps of
dt = P/1000 (one period). Prints ns per orbit-step (median of repeats) and the
final relative energy error (max and median over orbits) of each peer, the
spread of the repeats, and the peers that cannot run with the reason.

    python benches/peers/selfcheck.py [--n 1000] [--steps 1000] [--repeats 3]
                                      [--only NAME[,NAME]] [--quick]

This is a benchmark command: it drops OPENBLAS_CORETYPE / OPENBLAS_L2_SIZE from
its own environment (they slow a current numpy) before numpy is imported.
"""

from __future__ import annotations

import os
import sys

_dropped = [k for k in ("OPENBLAS_CORETYPE", "OPENBLAS_L2_SIZE") if os.environ.pop(k, None) is not None]

if __package__ in (None, ""):
    # run as a script: make `peers` importable from the benches/ folder
    sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    __package__ = "peers"

import argparse  # noqa: E402
import platform  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from . import PEERS, available, get, make_orbits, PERIOD  # noqa: E402


def _blas_note() -> str:
    try:
        from threadpoolctl import threadpool_info
        info = [f"{d.get('internal_api')}:{d.get('architecture')}" for d in threadpool_info()
                if d.get("user_api") == "blas"]
        return ", ".join(info) or "no BLAS loaded"
    except Exception:
        return "threadpoolctl not installed"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=1000)
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--e", type=float, default=0.5)
    ap.add_argument("--repeats", type=int, default=3,
                    help="minimum repeats per peer (cheap peers get up to 21)")
    ap.add_argument("--only", default="", help="comma-separated peer names")
    ap.add_argument("--quick", action="store_true", help="one repeat, no warm-up")
    args = ap.parse_args(argv)

    y0 = make_orbits(args.n, e=args.e, a=1.0, seed=2024)
    dt = PERIOD / args.steps
    print(f"peers self-check: n={args.n} orbits, e={args.e}, a=1, {args.steps} steps of dt=P/{args.steps}"
          f" (t_end = {args.steps * dt:.6f})")
    print(f"python {platform.python_version()}, numpy {np.__version__}, {os.cpu_count()} cpus; "
          f"BLAS {_blas_note()}"
          + (f"; dropped {', '.join(_dropped)} for this run" if _dropped else ""))
    avail = available()
    names = [s for s in args.only.split(",") if s] or list(PEERS)
    unknown = [s for s in names if s not in PEERS]
    if unknown:
        print(f"unknown peers: {unknown}; known: {list(PEERS)}")
        return 2
    print(f"\n{'peer':<32s} {'ns/orbit-step':>13s} {'(min)':>8s} {'max|dE/E|':>10s} {'med|dE/E|':>10s} "
          f"{'spread':>7s}  notes")
    failures = 0
    for name in names:
        reason = avail[name]
        if reason is not None:
            print(f"{name:<32s} {'-':>13s} {'-':>8s} {'-':>10s} {'-':>10s} {'-':>7s}  unavailable: {reason}")
            continue
        # cheap peers get more repeats (their runs are milliseconds long: noisier)
        reps = 1 if args.quick else max(args.repeats, int(min(21, 60 / PEERS[name].cost)))
        kw: dict = {"repeats": reps}
        if args.quick:
            kw["warmup"] = 0
        t0 = time.perf_counter()
        try:
            res = get(name)(y0, args.steps, dt, **kw)
        except Exception as exc:
            failures += 1
            print(f"{name:<32s} FAILED: {type(exc).__name__}: {exc}")
            continue
        wall = time.perf_counter() - t0
        notes = []
        i = res.info
        if "force_evals_per_step" in i and i["force_evals_per_step"] != 1:
            notes.append(f"{i['force_evals_per_step']} force evals/step")
        if "scheme" in i and i["scheme"] == "DKD":
            notes.append("DKD")
        for k, label in (("taylor_steps_median", "taylor steps"), ("ias15_steps_median", "ias15 steps"),
                         ("steps_approx", "dop853 steps~")):
            if k in i:
                notes.append(f"{label} {i[k]:g}")
        if "order" in i:
            notes.append(f"order {i['order']}")
        if "jit_seconds" in i:
            notes.append(f"jit {i['jit_seconds']:.2f}s")
        if i.get("openmp") and i.get("threads", 1) > 1:
            notes.append("openmp")
        notes.append(f"{len(res.timing.samples)} reps, wall {wall:.1f}s")
        ok = np.all(np.isfinite(res.final)) and res.final.shape == y0.shape
        if not ok:
            failures += 1
            notes.append("BAD OUTPUT")
        ns_min = res.timing.min * 1e9 / (res.n * res.steps) if res.n * res.steps else float("nan")
        print(f"{name:<32s} {res.ns_per_orbit_step:13.2f} {ns_min:8.2f} {res.max_abs_energy_error:10.2e} "
              f"{res.median_abs_energy_error:10.2e} {res.timing.spread:7.0%}  {'; '.join(notes)}")
        sys.stdout.flush()
    c_reason = avail.get("c-leapfrog-soa")
    if c_reason is None and any(n.startswith("c-") for n in names):
        from .c_peer import build
        _, info = build()
        print(f"\nC peer: {info.compiler_version}; flags {' '.join(info.flags)}; block {info.block}")
        vec = info.vectorised_functions()
        print("C peer: loops vectorised by the compiler: "
              + (", ".join(f"{k} ({v})" for k, v in sorted(vec.items())) if vec
                 else "none reported (not GCC, or not vectorised)"))
        for note in info.notes:
            print(f"C peer note: {note}")
    print("\nns/orbit-step = median (and min) time of the repeats / (orbits * steps); spread ="
          " (max - min)/median of the repeats; adaptive peers (heyoka, IAS15, DOP853)"
          " are normalised by the same nominal steps, i.e. cost per dt of one orbit.")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
