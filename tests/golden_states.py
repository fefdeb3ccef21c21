"""Final states of a fixed set of runs (every system x every method, plain and compensated
sums, a batch with an orbit that stops), recorded so that a refactor can be checked to change
no bit. `python tests/golden_states.py --write` records them into data/golden_states.npz;
tests/test_golden_states.py compares a fresh run with the record.

Regenerate only in a commit of its own that says which change of results was intended."""

from __future__ import annotations

import argparse
import warnings
from pathlib import Path

import numpy as np

import keplerfast as kf

RECORD = Path(__file__).parent / "data" / "golden_states.npz"
STEPS = 300


def _kepler_batch() -> np.ndarray:
    # Three regular orbits (e = 0, 0.5, 0.9, from pericentre) and one from apocentre whose
    # pericentre 0.02 lies inside the collision radius 0.05, so the batch has an orbit that
    # stops (after about 110 steps).
    rows = []
    for q, e in ((1.0, 0.0), (0.5, 0.5), (0.1, 0.9)):
        v = np.sqrt((1 + e) / q)
        rows.append([q, 0.0, 0.0, 0.0, v * np.cos(0.3), v * np.sin(0.3)])
    apo, e = 0.98, 0.96
    rows.append([-apo, 0.0, 0.0, 0.0, -np.sqrt((1 - e) / apo), 0.0])
    return np.array(rows)


def cases() -> dict[str, tuple[kf.System, np.ndarray, float]]:
    """(system, batch, dt) by a stable name."""
    kepler = _kepler_batch()
    radial = np.array([[1.0, 0.0, 0.0, 1.0], [0.5, 1.0, 0.1, 5.0], [2.0, -1.0, -0.2, 0.1]])
    two_body = kf.TwoBody(1.0, 0.5, collision_radius=0.05)
    relative = two_body.from_relative(np.zeros(3), np.array([0.0, 0.01, 0.0]), kepler[:, :3], kepler[:, 3:] * np.sqrt(1.5))
    return {
        "SimplePendulum": (kf.SimplePendulum(), np.array([[0.1, 0.0], [3.0, 0.0], [0.0, 7.0]]), 0.01),
        "SphericalPendulum": (
            kf.SphericalPendulum(),
            np.array([[0.5, 0.0, 0.0, 2.0], [2.5, 1.0, 0.3, 0.0], [1e-3, 0.0, 1.0, 0.5]]),
            0.01,
        ),
        "RadialKepler": (kf.RadialKepler(), radial, 0.01),
        "RadialKepler(c)": (kf.RadialKepler(c=30.0), radial, 0.01),
        "Kepler": (kf.Kepler(collision_radius=0.05), kepler, 0.01),
        "Kepler(c)": (kf.Kepler(c=30.0, collision_radius=0.05), kepler, 0.01),
        "TwoBody": (two_body, relative, 0.01),
    }


def run_all() -> dict[str, np.ndarray]:
    out: dict[str, np.ndarray] = {}
    for name, (system, y0, dt) in cases().items():
        for method in system.methods:
            for compensated in (False, True):
                key = f"{name}|{method}|{'compensated' if compensated else 'plain'}"
                # The batch holds orbits the coarse methods do not resolve: a record of
                # bits, so their energy-drift warning is expected.
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", kf.EnergyDriftWarning)
                    traj = kf.integrate(system, y0, dt, STEPS, method=method, compensated=compensated,
                                        monitor=True)
                out[key + "|final"] = np.asarray(traj.final)
                out[key + "|status"] = np.asarray(traj.status).astype("U16")
                out[key + "|stop_step"] = np.asarray(traj.stop_step, dtype=np.int64)
                out[key + "|max_energy_error"] = np.asarray(traj.max_energy_error)
                out[key + "|t"] = np.asarray(traj.t)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--write", action="store_true", help="record the current results")
    args = parser.parse_args()
    results = run_all()
    if args.write:
        RECORD.parent.mkdir(exist_ok=True)
        np.savez_compressed(RECORD, **results)
        print(f"recorded {len(results)} arrays into {RECORD}")
    else:
        print(f"{len(results)} arrays computed (use --write to record them)")


if __name__ == "__main__":
    main()
