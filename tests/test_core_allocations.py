"""Every large allocation of the core is fallible: under an address-space limit a run
either completes, is refused by the size check, or raises MemoryError, wherever the
limit falls (never an abort)."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest

import keplerfast as kf

N = 10**6

# Limits the address space to what the process holds plus `extra` bytes, then runs.
SCRIPT = textwrap.dedent(
    f"""
    import resource, sys
    import numpy as np, keplerfast as kf
    y = np.zeros(({N}, 6)); y[:, 0] = 1.0; y[:, 4] = 1.0
    with open("/proc/self/status") as f:
        held = next(int(line.split()[1]) * 1024 for line in f if line.startswith("VmSize:"))
    limit = held + int(sys.argv[1])
    resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
    try:
        sim = kf.Simulation(kf.Kepler(), y, 1e-3, method=sys.argv[2], monitor=True)
        sim.step(2)
        sim.state
        sim.status
        sim._engine.snapshot()
        print("ran")
    except MemoryError:
        print("MemoryError")
    except ValueError as exc:
        # The size check refusing the run before any work: as good.
        print("refused" if "memory" in str(exc) else repr(exc))
    """
)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="RLIMIT_AS and /proc are Linux's")
@pytest.mark.parametrize("method", ["yoshida4", "logh"])
def test_a_memory_limit_gives_memory_error_never_an_abort(method: str) -> None:
    engine = kf._core.engine_bytes("Kepler", [("gm", 1.0), ("collision_radius", 0.0)], method, N)
    outcomes = []
    # Room for less than the engine, for the engine but not the rest, and for everything.
    for extra in [engine // 4, 2 * engine, 20 * engine]:
        run = subprocess.run([sys.executable, "-c", SCRIPT, str(extra), method], capture_output=True, text=True)
        assert run.returncode == 0, (extra, run.returncode, run.stderr[-2000:])
        outcomes.append(run.stdout.strip())
    assert outcomes[0] in {"MemoryError", "refused"} and outcomes[-1] == "ran", outcomes
    assert set(outcomes) <= {"MemoryError", "refused", "ran"}, outcomes
