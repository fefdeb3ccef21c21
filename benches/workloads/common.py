"""What every workload shares: the run Context (options, printing, timing, targets).

    ctx.quick, ctx.threads (list of thread counts), ctx.out (Path), ctx.min_repeats
    ctx.orbits(n, e=0.5)                  -> (n, 6) random-orientation/phase orbits, a = 1
    ctx.time_kf(y0, dt, steps, method=..., threads=..., compensated=..., monitor=...)
                                          -> Meas (keplerfast, wall time of kf.integrate)
    ctx.peer(name, y0, steps, dt, **kw)   -> Meas, or None (one line says why it was skipped)
    ctx.table(columns, rows)              -> prints an aligned table
    ctx.target(text, value, limit, better="lower"|"higher") -> dict, prints met / not met

Timing: every figure is the median of repeats (peers.timing.measure); the repeats and the
spread (max - min)/median are printed next to it. keplerfast is timed around the whole
`kf.integrate` call (the user's view: argument checks, allocation, the GIL-free kernel).
"""

from __future__ import annotations

import math
import os
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np

import keplerfast as kf
import peers
from peers import PERIOD, energy_error, make_orbits, measure

__all__ = ["Context", "Meas", "PERIOD", "faster", "fmt_ns", "fmt_ratio", "fmt_s", "fmt_e", "timed"]


def timed(timing: Any, scale: float = 1.0) -> dict[str, Any]:
    """A Timing's figures as Meas fields (wall and CPU), each multiplied by `scale`."""
    return {"seconds": timing.median * scale, "seconds_min": timing.min * scale,
            "spread": timing.spread, "repeats": len(timing.samples),
            "samples": [x * scale for x in timing.samples],
            "cpu_seconds": timing.cpu_median * scale if timing.cpu_samples else None,
            "cpu_samples": [x * scale for x in timing.cpu_samples]}


@dataclass
class Meas:
    """One timed configuration (keplerfast or a peer)."""

    label: str
    code: str                     # "keplerfast" or the peer registry name
    n: int
    steps: int
    dt: float
    seconds: float                # median of the repeats
    seconds_min: float
    spread: float                 # (max - min) / median
    repeats: int
    samples: list[float]
    final_energy_error: float     # max over orbits of |E_final - E0|/|E0|
    max_energy_error: float | None = None   # keplerfast monitor=True: max over orbits and steps
    threads: int = 1
    info: dict[str, Any] = field(default_factory=dict)
    cpu_seconds: float | None = None   # median process CPU time of the repeats (all threads)
    cpu_samples: list[float] = field(default_factory=list)

    @property
    def cpu_share(self) -> float | None:
        """CPU seconds per wall second: below the thread count when the run was descheduled."""
        if self.cpu_seconds is None or not self.seconds > 0 or not math.isfinite(self.cpu_seconds):
            return None
        return self.cpu_seconds / self.seconds

    @property
    def ns_per_orbit_step(self) -> float:
        work = self.n * self.steps
        return self.seconds * 1e9 / work if work else float("nan")

    @property
    def ns_min(self) -> float:
        work = self.n * self.steps
        return self.seconds_min * 1e9 / work if work else float("nan")

    def to_json(self) -> dict[str, Any]:
        d = asdict(self)
        d["ns_per_orbit_step"] = self.ns_per_orbit_step
        d["ns_per_orbit_step_min"] = self.ns_min
        return d


def fmt_ns(x: float | None) -> str:
    if x is None or not math.isfinite(x):
        return "-"
    return f"{x:.3g}" if x < 100 else f"{x:.0f}"


def fmt_s(x: float | None) -> str:
    if x is None or not math.isfinite(x):
        return "-"
    if x < 1e-3:
        return f"{x * 1e6:.0f} µs"
    if x < 1:
        return f"{x * 1e3:.1f} ms"
    return f"{x:.2f} s"


def fmt_e(x: float | None) -> str:
    return "-" if x is None or not math.isfinite(x) else f"{x:.1e}"


def fmt_ratio(x: float | None) -> str:
    return "-" if x is None or not math.isfinite(x) else f"{x:.2f}×"


def faster(speedup: float | None) -> str:
    """'2.10× faster' for a speed-up above 1, '1.54× slower' below."""
    if speedup is None or not math.isfinite(speedup) or speedup <= 0:
        return "-"
    return f"{speedup:.2f}× faster" if speedup >= 1 else f"{1 / speedup:.2f}× slower"


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, Meas):
        return _jsonable(x.to_json())
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, (np.floating, float)):
        v = float(x)
        return v if math.isfinite(v) else None
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, (np.bool_, bool)):
        return bool(x)
    if isinstance(x, Path):
        return str(x)
    if x is None or isinstance(x, (int, str)):
        return x
    return repr(x)


class Context:
    def __init__(self, *, quick: bool, threads: Sequence[int], out: Path,
                 min_repeats: int | None = None, stream=None) -> None:
        self.quick = bool(quick)
        self.threads = sorted({max(1, int(t)) for t in threads}) or [1]
        self.out = Path(out)
        self.min_repeats = min_repeats
        self.stream = stream or sys.stdout
        self.kepler = kf.Kepler(1.0)
        self._avail: dict[str, str | None] | None = None
        self._skipped: set[str] = set()
        self.rounds = 2 if self.quick else 3   # interleaved rounds in `interleave`
        self._share = 1.0                      # fraction of the timing budget per call

    # --- printing -------------------------------------------------------------------

    def say(self, text: str = "") -> None:
        print(text, file=self.stream)
        self.stream.flush()

    def table(self, columns: Sequence[str], rows: Iterable[Sequence[Any]],
              align: str | None = None) -> None:
        """Aligned table: first column left, the rest right (or `align`, one char per column)."""
        rows = [[("-" if c is None else str(c)) for c in r] for r in rows]
        cols = [str(c) for c in columns]
        widths = [max([len(cols[i])] + [len(r[i]) for r in rows if i < len(r)]) for i in range(len(cols))]
        align = align or ("l" + "r" * (len(cols) - 1))

        def line(cells: Sequence[str]) -> str:
            out = []
            for i, w in enumerate(widths):
                c = cells[i] if i < len(cells) else ""
                out.append(c.ljust(w) if align[i] == "l" else c.rjust(w))
            return "  ".join(out).rstrip()

        self.say(line(cols))
        self.say(line(["-" * w for w in widths]))
        for r in rows:
            self.say(line(r))

    def target(self, text: str, value: float | None, limit: float, better: str = "lower",
               shown: str | None = None, why_missing: str = "",
               of: Sequence[Any] = (), ratio_of: tuple[Any, Any] | None = None) -> dict[str, Any]:
        """Print `target: text → met / not met` and return it as a dict.

        value is the measured figure (e.g. keplerfast/C time ratio), limit the target's bound;
        better="lower" means met when value <= limit, "higher" when value >= limit. `of`: the
        measurements behind it; a spread over 50 % in any of them is flagged as noisy.
        ratio_of=(numerator, denominator): value is a ratio of these two measurements' wall
        times; the same ratio from their CPU times is printed beside it with its own verdict
        (on a loaded machine the steadier figure).
        """
        if value is None or not math.isfinite(value):
            met = None
            verdict = "not evaluated" + (f" ({why_missing})" if why_missing else "")
        else:
            met = bool(value <= limit) if better == "lower" else bool(value >= limit)
            verdict = ("met" if met else "NOT MET") + (f" ({shown})" if shown else f" ({value:.3g})")
        spread = max([float(m["spread"] if isinstance(m, dict) else m.spread) for m in of if m is not None],
                     default=0.0)
        noisy = spread > 0.5
        if noisy and met is not None:
            verdict += f"; noisy, spread up to {spread:.0%}: rerun on a quiet machine"
        cpu_value = cpu_met = None
        if ratio_of is not None and met is not None and None not in ratio_of:
            shares = [m.cpu_share for m in ratio_of]
            if None not in shares and shares[1] > 0:
                cpu_value = value * shares[0] / shares[1]
                cpu_met = bool(cpu_value <= limit) if better == "lower" else bool(cpu_value >= limit)
                verdict += f"; CPU time {cpu_value:.3g} → {'met' if cpu_met else 'NOT MET'}"
        self.say(f"  target: {text} → {verdict}")
        return {"target": text, "value": value, "limit": limit, "better": better, "met": met,
                "cpu_value": cpu_value, "cpu_met": cpu_met,
                "shown": shown, "note": (why_missing or None) if met is None else None, "max_spread": spread if of else None,
                "noisy": noisy}

    # --- problems -------------------------------------------------------------------

    def orbits(self, n: int, e: float = 0.5, seed: int = 20240) -> np.ndarray:
        return make_orbits(int(n), e=e, a=1.0, gm=1.0, seed=seed)

    # --- repeats --------------------------------------------------------------------

    def repeats_for(self, seconds: float) -> int:
        """Repeats for a run that takes `seconds` once: ~1 s (quick) / ~3 s (full) in total,
        between 3 and 15 (quick: 1 to 7; runs over 0.3 s get 1)."""
        if self.quick:
            lo, hi, budget = (1 if seconds > 0.3 else 3), 7, 1.0
        else:
            lo, hi, budget = 3, 15, 3.0
        if self._share < 1.0:  # one of several interleaved rounds
            lo, hi, budget = max(1, math.ceil(lo * self._share)), max(1, math.ceil(hi * self._share)), budget * self._share
        if self.min_repeats is not None:
            lo = max(lo, math.ceil(self.min_repeats * self._share))
            hi = max(hi, lo)
        return int(min(hi, max(lo, budget / max(seconds, 1e-9))))

    def peer_repeats(self, name: str) -> dict[str, int]:
        """repeats/warmup for a peer from its registry cost (there is no free trial run)."""
        cost = peers.PEERS[name].cost if name in peers.PEERS else 1.0
        if cost >= 50:
            kw = {"repeats": 1 if self.quick else 3, "warmup": 0}
        elif cost <= 1:   # the C SoA kernels: milliseconds, so noisy, and cheap to repeat
            kw = {"repeats": 7 if self.quick else 11, "warmup": 1}
        else:
            kw = {"repeats": 3 if self.quick else 5, "warmup": 1}
        if self.min_repeats is not None:
            kw["repeats"] = max(kw["repeats"], self.min_repeats)
        if self._share < 1.0:
            kw["repeats"] = max(1, math.ceil(kw["repeats"] * self._share))
        return kw

    def interleave(self, makers: Sequence[Any], rounds: int | None = None) -> list[Meas | None]:
        """Call each `maker() -> Meas | None` in turn, `rounds` times (ABCABC...), and merge each
        one's samples: a slow phase of a shared machine then hits every contender alike, so
        their ratios are fairer than from back-to-back blocks of repeats."""
        rounds = self.rounds if rounds is None else max(1, int(rounds))
        got: list[list[Meas]] = [[] for _ in makers]
        dead = [False] * len(makers)
        share, self._share = self._share, 1.0 / rounds
        try:
            for _ in range(rounds):
                for i, mk in enumerate(makers):
                    if dead[i]:
                        continue
                    m = mk()
                    if m is None:
                        dead[i] = True
                    else:
                        got[i].append(m)
        finally:
            self._share = share
        return [_merge(g) if g and not dead[i] else None for i, g in enumerate(got)]

    # --- keplerfast -----------------------------------------------------------------

    def time_kf(self, y0: np.ndarray, dt: float, steps: int, *, method: str, threads: int = 1,
                compensated: bool = False, monitor: bool = False, label: str | None = None,
                repeats: int | None = None, warmup: bool = True) -> Meas:
        """Median wall time of kf.integrate(Kepler(1), y0, dt, steps, save_every=None, ...).

        One untimed warm-up call (thread pool, page faults) sizes the run; `repeats` (default:
        adaptive, see repeats_for) timed calls follow. warmup=False needs `repeats`."""
        def call():
            return kf.integrate(self.kepler, y0, dt, steps, method=method, save_every=None,
                                monitor=monitor, threads=threads, compensated=compensated)

        t_warm = None
        if warmup or repeats is None:
            warm_timing, _ = measure(call, repeats=1, warmup=0)
            t_warm = warm_timing.samples[0]
        reps = repeats if repeats is not None else self.repeats_for(t_warm)
        # a run of over a second gains nothing from a warm-up: keep that call as a sample
        keep_warm = warmup and repeats is None and t_warm is not None and t_warm > 1.0 and reps > 1
        timing, traj = measure(call, repeats=reps - 1 if keep_warm else reps, warmup=0)
        if keep_warm:
            timing.samples.insert(0, warm_timing.samples[0])
            timing.cpu_samples.insert(0, warm_timing.cpu_samples[0])
        y0_2d = np.asarray(y0).reshape(-1, 6)
        fin = np.asarray(traj.final).reshape(-1, 6)
        ferr = np.abs(energy_error(y0_2d, fin))
        mx = None
        if monitor and traj.max_energy_error is not None:
            mx = float(np.nanmax(np.asarray(traj.max_energy_error)))
        status = np.asarray(traj.status).ravel()
        bad = int(np.sum(status != "ok"))
        kind = "compensated" if compensated else "plain"
        return Meas(label=label or f"keplerfast {method} {kind}", code="keplerfast",
                    n=y0_2d.shape[0], steps=int(steps), dt=float(dt), **timed(timing),
                    final_energy_error=float(np.nanmax(ferr)),
                    max_energy_error=mx, threads=int(threads),
                    info={"method": method, "compensated": compensated, "monitor": monitor,
                          "orbits_not_ok": bad, "warmup_seconds": t_warm})

    def time_kf_step(self, y0: np.ndarray, dt: float, steps: int, *, method: str, threads: int = 1,
                     compensated: bool = False, label: str | None = None) -> Meas:
        """Median time of `sim.step(steps)` on a fresh kf.Simulation (built untimed): the
        kernel alone, without integrate's O(n) set-up and result conversion; comparable
        to the C peer's own clock, which leaves out its AoS <-> SoA copies."""
        def setup():
            return (kf.Simulation(self.kepler, y0, dt, method, compensated=compensated, monitor=False),)

        def call(sim):
            sim.step(steps, threads=threads)
            return sim

        t_warm, _ = measure(call, setup=setup, repeats=1, warmup=0)
        timing, sim = measure(call, setup=setup, repeats=self.repeats_for(t_warm.median), warmup=0)
        y0_2d = np.asarray(y0).reshape(-1, 6)
        fin = np.asarray(sim.state).reshape(-1, 6)
        kind = "compensated" if compensated else "plain"
        return Meas(label=label or f"keplerfast {method} {kind} (Simulation.step)", code="keplerfast",
                    n=y0_2d.shape[0], steps=int(steps), dt=float(dt), **timed(timing),
                    final_energy_error=float(np.nanmax(np.abs(energy_error(y0_2d, fin)))),
                    threads=int(threads),
                    info={"method": method, "compensated": compensated, "monitor": False,
                          "timed": "Simulation.step only"})

    # --- peers ----------------------------------------------------------------------

    def availability(self) -> dict[str, str | None]:
        if self._avail is None:
            self._avail = peers.available()
        return self._avail

    def peer(self, name: str, y0: np.ndarray, steps: int, dt: float, *, label: str | None = None,
             scale: float = 1.0, **kw) -> Meas | None:
        """Run a registered peer; None (and one printed line) when it cannot run.

        scale multiplies the time (a peer run on fewer orbits standing for the full count);
        the Meas then counts n * scale orbits.
        """
        reason = self.availability().get(name, f"unknown peer {name!r}")
        if reason is not None:
            key = f"{name}: {reason}"
            if key not in self._skipped:
                self._skipped.add(key)
                self.say(f"  (skipped {name}: {reason})")
            return None
        opts = self.peer_repeats(name)
        opts.update(kw)
        try:
            res = peers.get(name)(y0, steps, dt, **opts)
        except Exception as exc:
            self.say(f"  (skipped {name}: failed: {type(exc).__name__}: {str(exc).strip()[:200]})")
            return None
        t = res.timing
        info = dict(res.info)
        if scale != 1.0:
            info["scaled_from_orbits"] = res.n
            info["time_scale"] = scale
        return Meas(label=label or name, code=name, n=int(round(res.n * scale)), steps=res.steps,
                    dt=res.dt, **timed(t, scale),
                    final_energy_error=res.max_abs_energy_error,
                    threads=int(info.get("threads", 1)), info=info)

    def jsonable(self, x: Any) -> Any:
        return _jsonable(x)


def _merge(ms: list[Meas]) -> Meas:
    import statistics

    if len(ms) == 1:
        return ms[0]
    samples = [s for m in ms for s in m.samples]
    cpu = [s for m in ms for s in m.cpu_samples] if all(m.cpu_samples for m in ms) else []
    med = statistics.median(samples)
    last = ms[-1]
    info = dict(last.info)
    info["rounds"] = len(ms)
    return Meas(label=last.label, code=last.code, n=last.n, steps=last.steps, dt=last.dt,
                seconds=med, seconds_min=min(samples),
                spread=(max(samples) - min(samples)) / med if len(samples) > 1 else 0.0,
                repeats=len(samples), samples=samples, final_energy_error=last.final_energy_error,
                max_energy_error=last.max_energy_error, threads=last.threads, info=info,
                cpu_seconds=statistics.median(cpu) if cpu else None, cpu_samples=cpu)


def machine_info() -> dict[str, Any]:
    """CPU model, cores, SIMD level, versions; everything cheap to find out."""
    import platform
    import subprocess

    cpu = platform.processor() or "?"
    simd_flags: list[str] = []
    cpu_model = None
    try:
        with open("/proc/cpuinfo") as f:
            for ln in f:
                low = ln.lower()
                if low.startswith("model name") and cpu == (platform.processor() or "?"):
                    cpu = ln.split(":", 1)[1].strip()
                elif low.startswith("model\t") or low.startswith("model "):
                    cpu_model = cpu_model or ln.split(":", 1)[1].strip()
                elif low.startswith("flags") and not simd_flags:
                    have = set(ln.split(":", 1)[1].split())
                    simd_flags = [x for x in ("sse4_2", "avx", "avx2", "fma", "avx512f", "avx512dq",
                                              "avx512vl", "neon", "asimd") if x in have]
    except OSError:
        pass
    try:
        affinity = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        affinity = None
    info: dict[str, Any] = {
        "cpu": cpu,
        "cpu_model_number": cpu_model,
        "cpu_simd_flags": simd_flags,
        "cores": os.cpu_count(),
        "cores_usable": affinity,
        "machine": platform.machine(),
        "os": platform.platform(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "keplerfast": getattr(kf, "__version__", "?"),
        "simd_level": kf.simd_level(),
    }
    try:
        from keplerfast import _core
        info["keplerfast_lanes"] = int(getattr(_core, "LANES", 0)) or None
        st = os.stat(_core.__file__)
        info["keplerfast_core"] = {"path": _core.__file__, "bytes": st.st_size,
                                   "mtime": time.strftime("%Y-%m-%dT%H:%M:%S", time.localtime(st.st_mtime))}
    except Exception:
        pass
    for lib in ("rebound", "heyoka", "scipy", "matplotlib"):
        try:
            mod = __import__(lib)
            info[lib] = getattr(mod, "__version__", "?")
        except Exception as exc:
            info[lib] = f"unavailable ({type(exc).__name__})"
    try:
        info["rustc"] = subprocess.run(["rustc", "--version"], capture_output=True, text=True,
                                       timeout=10).stdout.strip() or None
    except Exception:
        info["rustc"] = None
    try:
        info["loadavg_start"] = list(os.getloadavg())
    except OSError:
        pass
    return info


def c_build_info() -> dict[str, Any] | None:
    """The C peer's compiler and flags (None when it is not available)."""
    try:
        from peers import c_peer
        if c_peer.available() is not None:
            return None
        _, b = c_peer.build()
        return {"compiler": b.compiler_version, "flags": " ".join(b.flags), "openmp": b.openmp,
                "block": b.block, "vectorised": b.vectorised_functions(), "notes": b.notes}
    except Exception as exc:
        return {"error": f"{type(exc).__name__}: {exc}"}
