"""`memory`: peak RSS of one big kf.integrate call, in a fresh subprocess.

The child imports keplerfast and numpy, builds y0 (n, 6) chunk by chunk (so building it
leaves no peak above the resident size), records its resident size (VmRSS), runs
kf.integrate(kf.Kepler(), y0, P/1000, steps, save_every=None) with the defaults
(yoshida4, compensated, all cores) and records the peak. The peak is VmHWM after resetting
it (/proc/self/clear_refs) just before the call: on Linux, ru_maxrss of a freshly exec'd
child still holds the peak of the process that spawned it (the harness, hundreds of MiB
by then); ru_maxrss is the fallback elsewhere and is recorded too. The increase
(peak - RSS before) is compared with the bytes of the input array plus the output
arrays (y, final): target under 2x.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

from . import register
from .common import Context

BENCHES = Path(__file__).resolve().parent.parent

CHILD = r"""
import gc, json, resource, sys, time
sys.path.insert(0, sys.argv[3])
import numpy as np
import keplerfast as kf
from peers.common import make_orbits, PERIOD

def status(key):
    try:
        with open("/proc/self/status") as f:
            for ln in f:
                if ln.startswith(key + ":"):
                    return int(ln.split()[1]) * 1024
    except OSError:
        pass
    return None

def maxrss():
    r = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return r if sys.platform == "darwin" else r * 1024

def reset_peak():
    # Linux: writing 5 to clear_refs resets the peak RSS (VmHWM) to the current RSS
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
        return True
    except OSError:
        return False

n, steps = int(sys.argv[1]), int(sys.argv[2])
y0 = np.empty((n, 6))
chunk = 1 << 15
for i in range(0, n, chunk):
    k = min(chunk, n - i)
    y0[i:i + k] = make_orbits(k, e=0.5, seed=1000 + i)
gc.collect()
maxrss_before = maxrss()
was_reset = reset_peak()
rss_before = status("VmRSS")
hwm_before = status("VmHWM")
t0 = time.perf_counter()
traj = kf.integrate(kf.Kepler(), y0, PERIOD / 1000, steps, save_every=None)
seconds = time.perf_counter() - t0
hwm_after = status("VmHWM")
maxrss_after = maxrss()
rss_after = status("VmRSS")
if was_reset and rss_before is not None and hwm_after is not None:
    source, base, peak_after = "VmHWM (reset by /proc/self/clear_refs)", rss_before, hwm_after
else:
    source, base, peak_after = "ru_maxrss", (rss_before or maxrss_before), maxrss_after
final_shares = bool(np.shares_memory(traj.y, traj.final))
out_bytes = traj.y.nbytes + (0 if final_shares else traj.final.nbytes)
print(json.dumps({"n": n, "steps": steps, "seconds": seconds, "peak_source": source,
                  "rss_before": base, "peak_after": peak_after, "rss_after": rss_after,
                  "hwm_before_reset": hwm_before, "ru_maxrss_before": maxrss_before,
                  "ru_maxrss_after": maxrss_after,
                  "input_bytes": y0.nbytes, "y_bytes": traj.y.nbytes, "final_bytes": traj.final.nbytes,
                  "final_shares_y": final_shares, "output_bytes": out_bytes,
                  "status_bytes": getattr(traj.status, "nbytes", 0), "method": traj.method,
                  "ok": int(np.sum(np.asarray(traj.status) == "ok"))}))
"""


def _mb(b: float | None) -> str:
    return "-" if b is None else f"{b / 2**20:.1f} MiB"


@register("memory", "peak RSS of kf.integrate on 10^6 orbits vs input + output bytes", order=50)
def memory(ctx: Context) -> dict[str, Any]:
    n, steps = (100_000, 100) if ctx.quick else (1_000_000, 1000)
    ctx.say(f"fresh subprocess: kf.integrate(kf.Kepler(), y0 ({n}, 6), P/1000, {steps}, save_every=None) "
            "(defaults: yoshida4, compensated, all cores)")
    env = dict(os.environ)
    proc = subprocess.run([sys.executable, "-c", CHILD, str(n), str(steps), str(BENCHES)],
                          capture_output=True, text=True, env=env, timeout=3600)
    if proc.returncode != 0:
        err = (proc.stderr.strip().splitlines() or ["?"])[-1]
        ctx.say(f"  (memory child failed: {err})")
        return {"error": err}
    r = json.loads(proc.stdout.strip().splitlines()[-1])
    inc = r["peak_after"] - r["rss_before"]
    ref = r["input_bytes"] + r["output_bytes"]
    ratio = inc / ref
    r.update({"increase_bytes": inc, "reference_bytes": ref, "ratio": ratio})
    ctx.table(["quantity", "bytes"], [
        ["RSS after imports and y0 (VmRSS)", _mb(r["rss_before"])],
        ["peak RSS during integrate" + (" (VmHWM)" if r["peak_source"] != "ru_maxrss" else " (ru_maxrss)"), _mb(r["peak_after"])],
        ["increase (peak - RSS before)", _mb(inc)],
        ["input y0", _mb(r["input_bytes"])],
        ["output y (n, 2, 6)" + (" (final is a view of y)" if r["final_shares_y"] else ""), _mb(r["y_bytes"])],
        ["output final (n, 6)", _mb(r["final_bytes"])],
        ["input + output", _mb(ref)],
    ])
    if r["peak_source"] != "ru_maxrss":
        ctx.say(f"  (ru_maxrss: {_mb(r['ru_maxrss_before'])} before, {_mb(r['ru_maxrss_after'])} after; on Linux it "
                "keeps the peak of the process that spawned the child across exec, so VmHWM, reset "
                "after y0 was built, is the figure used)")
    ctx.say(f"  integrate took {r['seconds']:.2f} s; {r['ok']} of {n} orbits ok")
    tgt = ctx.target("peak memory increase under 2× (input + output)", ratio, 2.0, "lower",
                     shown=f"{_mb(inc)} / {_mb(ref)} = {ratio:.2f}×")
    r["targets"] = [tgt]
    return r
