"""The exact Kepler drift (`kepler`, the drift of `wh*`, `propagate_kepler`) against an
independent extended-precision reference, its exact symmetries, and the collisions a
drift passes inside a step."""

from __future__ import annotations

import math
import zlib

import mpmath as mp
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import keplerfast as kf
from kepler_reference import flow, flow_ld

EPS = 2.0**-52
DRIFT_METHODS = ("kepler", "wh", "wh4", "wh6")


def random_state(rng: np.random.Generator, e: float, q: float = 1.0, gm: float = 1.0) -> np.ndarray:
    """A state on the conic (q, e) at a random true anomaly (inside the asymptotes), random plane."""
    a = q / (1.0 - e)
    limit = math.pi if e < 1.0 else 0.95 * math.acos(-1.0 / e)
    nu = rng.uniform(-limit, limit)
    return kf.state_from_elements(gm, a, e, rng.uniform(0, math.pi), rng.uniform(0, 2 * math.pi),
                                  rng.uniform(0, 2 * math.pi), nu)


# (name, eccentricity range, time range in periods; None: |t| <= 20 sqrt(q³/GM)). Each drift
# is within 4 eps |r| beyond twice the problem's conditioning (the effect of 1-ulp input
# perturbations, estimated by the long-double reference): measured, at most 0.94 times it.
REGIMES = [
    ("ellipse, half a period", (0.0, 0.7), 0.5),
    ("ellipse, many periods", (0.0, 0.7), 100.0),
    ("eccentric ellipse", (0.9, 0.999), 0.5),
    ("near-parabolic", (1.0 - 1e-6, 1.0 + 1e-6), None),
    ("hyperbola", (1.1, 5.0), None),
]


@pytest.mark.parametrize("name,e_range,periods", REGIMES, ids=[r[0] for r in REGIMES])
def test_the_drift_matches_an_extended_precision_reference(name, e_range, periods) -> None:
    rng = np.random.default_rng(zlib.crc32(name.encode()))
    for _ in range(40):
        e = rng.uniform(*e_range)
        y0 = random_state(rng, e)
        if e < 1.0 and periods is not None:
            period = 2 * math.pi * (1.0 / (1.0 - e)) ** 1.5
            t = rng.uniform(-periods, periods) * period
        else:
            t = rng.uniform(-20.0, 20.0)
        got = kf.propagate_kepler(1.0, y0, t)
        ref = np.array(flow(1.0, y0, t))
        scale = EPS * np.linalg.norm(ref[:3])
        conditioning = flow_ld(1.0, y0[None], np.array([t]), sensitivity=True)[1][0] / scale
        error = np.linalg.norm(got[:3] - ref[:3]) / scale
        assert error <= 4.0 + 2.0 * conditioning, (
            f"{name}: e = {e!r}, t = {t!r}: {error:.1f} eps |r| at a conditioning of {conditioning:.1f}")


# The 10^5-pair sample against the long-double reference: (name, eccentricities, time
# span), 100 states x 100 times per regime, both signs of the time. Ellipses have a = 1
# (P = 2π, the span in periods), the others q = 1 (the span in units of sqrt(q³/GM)).
PAIR_REGIMES = [
    ("drift steps P/137.3, e < 0.9", lambda g, n: g.uniform(0.0, 0.9, n), 1 / 137.3),
    ("drift steps P/10, e < 0.9", lambda g, n: g.uniform(0.0, 0.9, n), 0.1),
    ("ellipse e < 0.7, half a period", lambda g, n: g.uniform(0.0, 0.7, n), 0.5),
    ("ellipse e < 0.7, 100 periods", lambda g, n: g.uniform(0.0, 0.7, n), 100.0),
    ("ellipse e 0.7 to 0.9", lambda g, n: g.uniform(0.7, 0.9, n), 1.0),
    ("ellipse e 0.9 to 0.999", lambda g, n: g.uniform(0.9, 0.999, n), 1.0),
    ("ellipse 1 - e 1e-8 to 1e-3", lambda g, n: 1.0 - 10.0 ** g.uniform(-8.0, -3.0, n), 1.0),
    ("near-parabolic |e - 1| < 1e-6", lambda g, n: 1.0 + g.uniform(-1e-6, 1e-6, n), 30.0),
    ("hyperbola e 1 + 1e-6 to 1.1", lambda g, n: 1.0 + 10.0 ** g.uniform(-6.0, -1.0, n), 30.0),
    ("hyperbola e 1.1 to 100", lambda g, n: 10.0 ** g.uniform(np.log10(1.1), 2.0, n), 1e3),
]


def pair_sample(name: str, eccentricities, span: float, n: int = 100) -> tuple[np.ndarray, np.ndarray]:
    """n states of one regime (random anomaly and plane) and n times in [-span, span]."""
    rng = np.random.default_rng(zlib.crc32(name.encode()))
    e = eccentricities(rng, n)
    ellipses = name.startswith(("drift", "ellipse"))
    y0 = np.array([random_state(rng, x, q=1.0 - x if ellipses else 1.0) for x in e])
    return y0, rng.uniform(-span, span, n) * (2 * math.pi if ellipses else 1.0)


def position_errors(y0: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """propagate_kepler's position error for every (state, time) pair and the problem's
    conditioning (the effect of 1-ulp input perturbations), both in eps |r|."""
    got = kf.propagate_kepler(1.0, y0, t).reshape(-1, 6)
    states = np.repeat(y0, t.size, axis=0)
    times = np.tile(t, y0.shape[0])
    ref, sensitivity = flow_ld(1.0, states, times, sensitivity=True)
    scale = EPS * np.linalg.norm(ref[:, :3].astype(np.float64), axis=-1)
    error = np.linalg.norm(got[:, :3] - ref[:, :3], axis=-1).astype(np.float64)
    return error / scale, sensitivity / scale


@pytest.mark.parametrize("name,eccentricities,span", PAIR_REGIMES, ids=[r[0] for r in PAIR_REGIMES])
def test_the_long_double_reference_agrees_with_mpmath(name, eccentricities, span) -> None:
    y0, t = pair_sample(name, eccentricities, span, n=6)
    ref, sensitivity = flow_ld(1.0, y0, t, sensitivity=True)
    for k in range(t.size):
        exact = np.array([np.longdouble(mp.nstr(c, 30)) for c in flow(1.0, y0[k], float(t[k]), rounded=False)])
        scale = EPS * float(np.linalg.norm(exact[:3]))
        # its own error is the conditioning times the long-double epsilon (2^-11 eps)
        assert float(np.linalg.norm(ref[k, :3] - exact[:3])) <= 0.01 * scale + sensitivity[k] / 256, name


# Bound per regime, in eps |r|: within 4 of the reference beyond `k` times the problem's
# conditioning (a double-precision solver sees its input rounded; for 1 - e -> 0 and for
# many periods that conditioning is far above 4). `k` is the measured worst case of each
# regime's 10^4 pairs, rounded up: P/10 0.68, half a period 1.84, 100 periods 0.68,
# e 0.7-0.9 2.66, e 0.9-0.999 0.90, 1 - e small 1.00, near-parabolic 0.89, hyperbola near
# 1 1.68, far hyperbola 0.70 (6.0 eps |r| at a conditioning of 2.9; 99.8% of its pairs
# within 4 eps |r|).
PAIR_BOUNDS = {
    "drift steps P/137.3, e < 0.9": 0.0,
    "drift steps P/10, e < 0.9": 1.0,
    "ellipse e < 0.7, half a period": 2.0,
    "ellipse e < 0.7, 100 periods": 1.0,
    "ellipse e 0.7 to 0.9": 3.0,
    "ellipse e 0.9 to 0.999": 1.5,
    "ellipse 1 - e 1e-8 to 1e-3": 1.5,
    "near-parabolic |e - 1| < 1e-6": 1.5,
    "hyperbola e 1 + 1e-6 to 1.1": 2.0,
    "hyperbola e 1.1 to 100": 1.0,
}


@pytest.mark.parametrize("name,eccentricities,span", PAIR_REGIMES, ids=[r[0] for r in PAIR_REGIMES])
def test_the_drift_over_ten_thousand_pairs_per_regime(name, eccentricities, span) -> None:
    y0, t = pair_sample(name, eccentricities, span)
    error, conditioning = position_errors(y0, t)
    k = PAIR_BOUNDS[name]
    worst = np.argmax(error - k * conditioning)
    assert np.all(error <= 4.0 + k * conditioning), (
        f"{name}: {error[worst]:.1f} eps |r| with conditioning {conditioning[worst]:.1f}; "
        f"{np.mean(error <= 4.0):.1%} of the pairs within 4 eps |r|")


@given(e=st.floats(0.0, 0.95), periods=st.floats(-0.5, 0.5), seed=st.integers(0, 2**32 - 1))
def test_a_drift_of_up_to_half_a_period_is_within_a_few_ulp(e: float, periods: float, seed: int) -> None:
    y0 = random_state(np.random.default_rng(seed), e, q=1.0 - e)
    error, conditioning = position_errors(y0[None], np.array([periods * 2 * math.pi]))
    assert error[0] <= 4.0 + 4.0 * conditioning[0]


def test_steps_ending_at_the_pericentre_keep_the_energy() -> None:
    # e = 0.9 from the pericentre at dt = P/10 over 1000 periods: every tenth step ends
    # there, where a plain-double drift lost ~10 eps of energy per passage (9e-13 in all).
    e = 0.9
    y0 = np.array([1 - e, 0.0, 0.0, 0.0, math.sqrt((1 + e) / (1 - e)), 0.0])
    for method in ("kepler", "wh"):
        run = kf.integrate(kf.Kepler(1.0), y0, 2 * math.pi / 10, 10_000, method=method, monitor=True)
        assert float(np.max(run.max_energy_error)) <= 1e-13, method
        plain = kf.integrate(kf.Kepler(1.0), y0, 2 * math.pi / 10, 10_000, method=method, monitor=True,
                             compensated=False)
        assert float(np.max(plain.max_energy_error)) <= 2e-13, method


def test_a_kepler_step_is_the_flow_propagate_kepler_gives_bit_for_bit() -> None:
    rng = np.random.default_rng(4)
    y0 = np.array([random_state(rng, e) for e in rng.uniform(0, 0.95, 64)])
    for dt in (2 * math.pi / 137.3, -0.7, 9.0):
        step = kf.integrate(kf.Kepler(1.0), y0, dt, 1, method="kepler", compensated=False).final
        assert np.array_equal(step, kf.propagate_kepler(1.0, y0, dt))


def test_a_batch_of_drifts_equals_each_orbit_alone() -> None:
    rng = np.random.default_rng(5)
    y0 = np.array([random_state(rng, e) for e in rng.uniform(0, 3.0, 45)])
    for method in DRIFT_METHODS:
        system = kf.Kepler(1.0) if method == "kepler" else kf.Kepler(1.0, c=50.0)
        batch = kf.integrate(system, y0, 0.3, 40, method=method).final
        alone = np.array([kf.integrate(system, y, 0.3, 40, method=method).final for y in y0[::7]])
        assert np.array_equal(batch[::7], alone), method


eccentricities = st.floats(0.0, 3.0).filter(lambda e: abs(e - 1.0) > 1e-9)
times = st.floats(-30.0, 30.0).filter(lambda t: abs(t) > 1e-6)


@given(e=eccentricities, t=times, seed=st.integers(0, 2**32 - 1))
def test_negative_time_is_the_exact_time_reverse(e: float, t: float, seed: int) -> None:
    y0 = random_state(np.random.default_rng(seed), e)
    reversed_v = np.concatenate([y0[:3], -y0[3:]])
    back = kf.propagate_kepler(1.0, y0, -t)
    fwd = kf.propagate_kepler(1.0, reversed_v, t)
    assert np.array_equal(back, np.concatenate([fwd[:3], -fwd[3:]]))


@given(e=eccentricities, t1=times, t2=times, seed=st.integers(0, 2**32 - 1))
def test_drifts_compose_and_conserve(e: float, t1: float, t2: float, seed: int) -> None:
    gm = 1.0
    y0 = random_state(np.random.default_rng(seed), e)
    one = kf.propagate_kepler(gm, y0, t1 + t2)
    two = kf.propagate_kepler(gm, kf.propagate_kepler(gm, y0, t1), t2)
    scale = np.linalg.norm(one[:3]) + np.linalg.norm(one[3:]) * (abs(t1) + abs(t2))
    assert np.linalg.norm(two[:3] - one[:3]) <= 1e-11 * scale
    system = kf.Kepler(gm)
    e0, e1 = system.energy(y0), system.energy(two)
    terms = float(np.dot(y0[3:], y0[3:]) / 2 + gm / np.linalg.norm(y0[:3]))
    assert abs(e1 - e0) <= 64 * EPS * terms
    h0, h1 = np.cross(y0[:3], y0[3:]), np.cross(two[:3], two[3:])
    assert np.linalg.norm(h1 - h0) <= 1e-12 * np.linalg.norm(y0[:3]) * np.linalg.norm(y0[3:])


@pytest.mark.parametrize("method", DRIFT_METHODS)
def test_a_pericentre_passed_inside_a_step_is_a_collision(method: str) -> None:
    # e = 0.9, a = 1 (q = 0.1, P = 2π) from true anomaly 150°, dt = P/2: every step ends
    # far out (r > 0.5) on either side, and every other one passes the pericentre.
    period = 2 * math.pi
    y0 = kf.state_from_elements(1.0, 1.0, 0.9, 0.3, 0.2, 0.1, math.radians(150.0))
    ends = kf.integrate(kf.Kepler(1.0), y0, period / 2, 4, method=method, save_every=1).y
    assert np.min(np.linalg.norm(ends[:, :3], axis=-1)) > 0.5
    inside = kf.integrate(kf.Kepler(1.0, collision_radius=0.2), y0, period / 2, 4, method=method)
    assert inside.status == "collision"
    outside = kf.integrate(kf.Kepler(1.0, collision_radius=0.05), y0, period / 2, 4, method=method)
    assert outside.status == "ok"


_SIMD_SCRIPT = """
import hashlib, math, numpy as np, keplerfast as kf
rng = np.random.default_rng(8)
e = rng.uniform(0, 3.0, 70)
y0 = np.array([kf.state_from_elements(1.0, 1 / (1 - x) if x < 1 else -1 / (x - 1), x, 0.4, 0.3, 0.2, 0.5) for x in e])
parts = [kf.propagate_kepler(1.0, y0, np.array([0.1, -2.0, 40.0]))]
for method in ("kepler", "wh", "wh4", "wh6"):
    system = kf.Kepler(1.0) if method == "kepler" else kf.Kepler(1.0, c=30.0)
    for comp in (True, False):
        parts.append(kf.integrate(system, y0, 2 * math.pi / 10, 50, method=method, compensated=comp).final)
print(kf.simd_level(), hashlib.sha256(b"".join(np.ascontiguousarray(p).tobytes() for p in parts)).hexdigest())
"""


def test_every_simd_level_gives_the_same_bits() -> None:
    import os
    import subprocess
    import sys

    digests = {}
    for level in ("baseline", "avx2", "native"):
        env = dict(os.environ, KEPLERFAST_SIMD=level)
        out = subprocess.run([sys.executable, "-c", _SIMD_SCRIPT], env=env, capture_output=True, text=True,
                             check=True).stdout.split()
        digests[out[0]] = out[1]
    assert len(set(digests.values())) == 1, digests
