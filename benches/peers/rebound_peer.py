"""REBOUND peers: what an astronomer would reach for.

Setup is G = 1, a central body of mass 1 at rest at the origin, and each orbit as a
massless particle (so G*(M+m) = 1 and the particle's state is the relative
coordinate). Simulations are built in `setup` (untimed); the timer covers the
`sim.steps(...)` / `sim.integrate(...)` calls alone.

Note: REBOUND's "leapfrog" (order 2) is drift-kick-drift with one force evaluation
per step, not kick-drift-kick: same cost and order, a different (equally valid)
phase of the Stormer-Verlet map, so its energy errors differ slightly from a KDK's.
`info["scheme"]` records which.

    leapfrog_testparticles(y0, steps, dt, *, repeats=3, warmup=1) -> PeerResult
        one simulation, the n orbits as test particles (N_active = 1).
    leapfrog_loop(y0, steps, dt, *, repeats=3, warmup=0) -> PeerResult
        a Python loop over n two-body simulations, REBOUND leapfrog.
    whfast_testparticles(y0, steps, dt, *, safe_mode=True, repeats=3, warmup=1) -> PeerResult
        one simulation, the n orbits as test particles, WHFast: one Kepler drift per
        orbit and step (the central body's kick on a test particle is inside the drift).
    whfast_loop(y0, steps, dt, *, safe_mode=True, repeats=3, warmup=0) -> PeerResult
        a Python loop over n two-body simulations, WHFast (Kepler drift: exact for a
        pure two-body problem up to round-off, so its energy error is ~1e-15).
    ias15(y0, steps, dt, *, epsilon=1e-9, mode="loop", repeats=1, warmup=0) -> PeerResult
        IAS15 to t = steps*dt exactly (exact_finish_time); mode="loop" gives every
        orbit its own adaptive step (the accuracy reference), mode="testparticles"
        puts all orbits in one simulation (one shared step). dt is the first trial
        step; real step counts in info.
"""

from __future__ import annotations

import numpy as np

from .common import PeerResult, missing_reason, as_states, check_steps_dt, energy_error
from .timing import measure

try:  # importable without rebound
    import rebound
    _IMPORT_EXC: BaseException | None = None
except Exception as exc:  # pragma: no cover - depends on the environment
    rebound = None
    _IMPORT_EXC = exc

__all__ = ["available", "leapfrog_testparticles", "leapfrog_loop", "whfast_testparticles", "whfast_loop",
           "ias15", "whfast_testparticle_sim", "testparticle_states"]


def available() -> str | None:
    return missing_reason("rebound", _IMPORT_EXC)


def _require() -> None:
    if _IMPORT_EXC is not None:
        raise RuntimeError(available())


def _version() -> str:
    return getattr(rebound, "__version__", "?")


def _new_sim(integrator: str, dt: float):
    sim = rebound.Simulation()
    sim.G = 1.0
    sim.integrator = integrator
    sim.dt = dt
    return sim


def _set_integrator_field(sim, name: str, value) -> None:
    """REBOUND 5: sim.integrator.<field>; REBOUND 3/4: sim.ri_<name>.<field>."""
    cfg = sim.integrator
    try:
        setattr(cfg, name, value)
        return
    except Exception:
        pass
    ri = getattr(sim, "ri_" + str(cfg), None)
    if ri is None:
        raise AttributeError(f"cannot set {name} on REBOUND integrator {cfg}")
    setattr(ri, name, value)


def _testparticle_sim(y: np.ndarray, integrator: str, dt: float):
    n = y.shape[0]
    sim = _new_sim(integrator, dt)
    sim.add(m=1.0)
    for _ in range(n):
        sim.add(m=0.0, x=1.0)  # placeholder, overwritten below
    data = np.zeros((n + 1, 6))
    data[1:] = y
    sim.set_serialized_particle_data(xyzvxvyvz=data)
    sim.N_active = 1
    sim.testparticle_type = 0  # test particles do not pull the central body
    return sim


def whfast_testparticle_sim(y0, dt: float, *, safe_mode: bool = True):
    """A REBOUND WHFast simulation of the orbits `y0` as test particles of a unit mass."""
    _require()
    sim = _testparticle_sim(as_states(y0), "whfast", dt)
    _set_integrator_field(sim, "safe_mode", 1 if safe_mode else 0)
    return sim


def testparticle_states(sim) -> np.ndarray:
    """The test particles' states relative to the central body (synchronised first)."""
    sim.synchronize()
    return _testparticle_states(sim)


def _testparticle_states(sim) -> np.ndarray:
    data = np.zeros((sim.N, 6))
    sim.serialize_particle_data(xyzvxvyvz=data)
    return data[1:] - data[0]


def _twobody_sim(state: np.ndarray, integrator: str, dt: float):
    sim = _new_sim(integrator, dt)
    sim.add(m=1.0)
    x, y, z, vx, vy, vz = (float(c) for c in state)
    sim.add(m=0.0, x=x, y=y, z=z, vx=vx, vy=vy, vz=vz)
    return sim


def _twobody_state(sim) -> np.ndarray:
    p0, p1 = sim.particles[0], sim.particles[1]
    return np.array([p1.x - p0.x, p1.y - p0.y, p1.z - p0.z,
                     p1.vx - p0.vx, p1.vy - p0.vy, p1.vz - p0.vz])


def leapfrog_testparticles(y0, steps: int, dt: float, *, repeats: int = 3,
                           warmup: int = 1) -> PeerResult:
    """One REBOUND simulation: unit mass + the n orbits as test particles, leapfrog."""
    _require()
    y = as_states(y0)
    steps, dt = check_steps_dt(steps, dt)

    def run(sim):
        sim.steps(steps)
        return sim

    timing, sim = measure(run, setup=lambda: (_testparticle_sim(y, "leapfrog", dt),),
                          repeats=repeats, warmup=warmup)
    final = _testparticle_states(sim)
    return PeerResult(name="rebound-leapfrog-testparticles", final=final, timing=timing,
                      n=y.shape[0], steps=steps, dt=dt, energy_error=energy_error(y, final),
                      info={"method": "leapfrog", "scheme": "DKD", "rebound": _version(),
                            "N_active": 1, "layout": "one simulation, test particles"})


def whfast_testparticles(y0, steps: int, dt: float, *, safe_mode: bool = True, repeats: int = 3,
                         warmup: int = 1) -> PeerResult:
    """One REBOUND simulation: unit mass + the n orbits as test particles, WHFast."""
    _require()
    y = as_states(y0)
    steps, dt = check_steps_dt(steps, dt)

    def run(sim):
        sim.steps(steps)
        return sim

    timing, sim = measure(run, setup=lambda: (whfast_testparticle_sim(y, dt, safe_mode=safe_mode),),
                          repeats=repeats, warmup=warmup)
    final = testparticle_states(sim)
    return PeerResult(name="rebound-whfast-testparticles" + ("" if safe_mode else "-unsafe"), final=final,
                      timing=timing, n=y.shape[0], steps=steps, dt=dt, energy_error=energy_error(y, final),
                      info={"method": "whfast", "scheme": "Wisdom-Holman (Kepler drift)",
                            "safe_mode": bool(safe_mode), "rebound": _version(), "N_active": 1,
                            "layout": "one simulation, test particles"})


def _loop(y: np.ndarray, steps: int, dt: float, integrator: str, repeats: int, warmup: int,
          configure=None):
    def setup():
        sims = [_twobody_sim(s, integrator, dt) for s in y]
        if configure is not None:
            for sim in sims:
                configure(sim)
        return (sims,)

    def run(sims):
        for sim in sims:
            sim.steps(steps)
        return sims

    timing, sims = measure(run, setup=setup, repeats=repeats, warmup=warmup)
    for sim in sims:
        if integrator == "whfast":
            sim.synchronize()
    final = np.array([_twobody_state(sim) for sim in sims]).reshape(-1, 6)
    return timing, final, sims


def leapfrog_loop(y0, steps: int, dt: float, *, repeats: int = 3, warmup: int = 0) -> PeerResult:
    """A Python loop over n two-body REBOUND simulations, leapfrog (DKD)."""
    _require()
    y = as_states(y0)
    steps, dt = check_steps_dt(steps, dt)
    timing, final, _ = _loop(y, steps, dt, "leapfrog", repeats, warmup)
    return PeerResult(name="rebound-leapfrog-loop", final=final, timing=timing, n=y.shape[0],
                      steps=steps, dt=dt, energy_error=energy_error(y, final),
                      info={"method": "leapfrog", "scheme": "DKD", "rebound": _version(),
                            "layout": "python loop over two-body simulations"})


def whfast_loop(y0, steps: int, dt: float, *, safe_mode: bool = True, repeats: int = 3,
                warmup: int = 0) -> PeerResult:
    """A Python loop over n two-body REBOUND simulations, WHFast (Jacobi, no corrector)."""
    _require()
    y = as_states(y0)
    steps, dt = check_steps_dt(steps, dt)

    def configure(sim):
        _set_integrator_field(sim, "safe_mode", 1 if safe_mode else 0)

    timing, final, _ = _loop(y, steps, dt, "whfast", repeats, warmup, configure)
    return PeerResult(name="rebound-whfast-loop" + ("" if safe_mode else "-unsafe"), final=final,
                      timing=timing, n=y.shape[0], steps=steps, dt=dt,
                      energy_error=energy_error(y, final),
                      info={"method": "whfast", "scheme": "Wisdom-Holman (Kepler drift)",
                            "safe_mode": bool(safe_mode), "rebound": _version(),
                            "layout": "python loop over two-body simulations"})


def ias15(y0, steps: int, dt: float, *, epsilon: float = 1e-9, mode: str = "loop",
          repeats: int = 1, warmup: int = 0) -> PeerResult:
    """IAS15 to t = steps*dt (exact finish time), for accuracy comparisons."""
    _require()
    y = as_states(y0)
    steps, dt = check_steps_dt(steps, dt)
    t_end = steps * dt
    n = y.shape[0]

    def configure(sim):
        _set_integrator_field(sim, "epsilon", float(epsilon))
        sim.exact_finish_time = 1

    if mode == "loop":
        def setup():
            sims = [_twobody_sim(s, "ias15", dt) for s in y]
            for sim in sims:
                configure(sim)
            return (sims,)

        def run(sims):
            for sim in sims:
                sim.integrate(t_end)
            return sims

        timing, sims = measure(run, setup=setup, repeats=repeats, warmup=warmup)
        final = np.array([_twobody_state(sim) for sim in sims]).reshape(-1, 6)
        nsteps = np.array([sim.steps_done for sim in sims])
    elif mode == "testparticles":
        def setup():
            sim = _testparticle_sim(y, "ias15", dt)
            configure(sim)
            return (sim,)

        def run(sim):
            sim.integrate(t_end)
            return sim

        timing, sim = measure(run, setup=setup, repeats=repeats, warmup=warmup)
        final = _testparticle_states(sim)
        nsteps = np.full(n, sim.steps_done)
    else:
        raise ValueError(f"mode must be 'loop' or 'testparticles', got {mode!r}")
    return PeerResult(name=f"rebound-ias15-{mode}-eps{epsilon:g}", final=final, timing=timing,
                      n=n, steps=steps, dt=dt, energy_error=energy_error(y, final),
                      info={"method": "ias15", "epsilon": epsilon, "mode": mode,
                            "rebound": _version(), "t_end": t_end,
                            "ias15_steps_median": float(np.median(nsteps)) if n else 0.0,
                            "ias15_steps_max": int(nsteps.max()) if n else 0})
