"""Peer implementations the keplerfast benchmarks compare against.

Every peer module imports without its library (the library is imported inside a
try block and `available()` says why a peer cannot run). The peers are an optional
`bench` extra of the project: pip install keplerfast[bench]
(rebound, heyoka, scipy, numpy); the C peer needs a C compiler on PATH.

Registry: `PEERS` maps a peer name to a `Peer` (module, function, fixed keyword
arguments, a description). Every peer's callable has the signature

    run(y0: ndarray (n, 6), steps: int, dt: float, **options) -> PeerResult

(see common.PeerResult: .final (n, 6), .timing (median of repeats),
.ns_per_orbit_step, .energy_error (n,), .info).

    available()          -> {name: None if it can run, else a one-line reason}
    runnable()           -> [names that can run]
    get(name)            -> callable run(y0, steps, dt, **options)
    run(name, y0, steps, dt, **options) -> PeerResult
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass, field
from typing import Any, Callable

from .common import PeerResult, energy_error, kepler_energy, make_orbits, PERIOD  # noqa: F401
from .timing import Timing, measure  # noqa: F401

__all__ = ["PEERS", "Peer", "available", "runnable", "get", "run", "PeerResult", "make_orbits",
           "PERIOD", "energy_error", "kepler_energy", "Timing", "measure"]


@dataclass(frozen=True)
class Peer:
    name: str
    module: str          # sub-module of this package
    function: str        # callable in it: f(y0, steps, dt, **kwargs) -> PeerResult
    kwargs: dict[str, Any] = field(default_factory=dict)
    description: str = ""
    adaptive: bool = False   # True: `steps` only sets the time span (steps * dt)
    cost: float = 1.0        # rough relative cost, for callers sizing their problems


def _p(name, module, function, description, adaptive=False, cost=1.0, **kwargs) -> Peer:
    return Peer(name, module, function, kwargs, description, adaptive, cost)


PEERS: dict[str, Peer] = {p.name: p for p in [
    _p("c-leapfrog-soa", "c_peer", "leapfrog", "C, SoA vectorised KDK leapfrog, 1 thread", threads=1),
    _p("c-leapfrog-soa-2t", "c_peer", "leapfrog", "C, SoA vectorised KDK leapfrog, 2 threads", threads=2),
    _p("c-yoshida4-soa", "c_peer", "yoshida4", "C, SoA vectorised Yoshida-4, 1 thread", threads=1),
    _p("c-yoshida4-soa-2t", "c_peer", "yoshida4", "C, SoA vectorised Yoshida-4, 2 threads", threads=2),
    _p("c-leapfrog-scalar", "c_peer", "leapfrog_scalar", "C, one orbit at a time, KDK leapfrog",
       cost=10, threads=1),
    _p("c-yoshida4-scalar", "c_peer", "yoshida4_scalar", "C, one orbit at a time, Yoshida-4",
       cost=30, threads=1),
    _p("numpy-leapfrog", "numpy_peer", "leapfrog", "numpy vectorised KDK leapfrog", cost=15),
    _p("rebound-leapfrog-testparticles", "rebound_peer", "leapfrog_testparticles",
       "REBOUND leapfrog (DKD), one simulation, orbits as test particles", cost=5),
    _p("rebound-leapfrog-loop", "rebound_peer", "leapfrog_loop",
       "REBOUND leapfrog (DKD), Python loop over two-body simulations", cost=50),
    _p("rebound-whfast-testparticles", "rebound_peer", "whfast_testparticles",
       "REBOUND WHFast, one simulation, orbits as test particles", cost=5),
    _p("rebound-whfast-loop", "rebound_peer", "whfast_loop",
       "REBOUND WHFast, Python loop over two-body simulations", cost=150),
    _p("rebound-ias15", "rebound_peer", "ias15",
       "REBOUND IAS15 (eps 1e-9), one simulation per orbit: accuracy reference",
       adaptive=True, cost=150),
    _p("heyoka-batch", "heyoka_peer", "batch",
       "heyoka taylor_adaptive_batch (SIMD batch), tol = machine epsilon", adaptive=True, cost=3),
    _p("scipy-dop853", "scipy_peer", "dop853",
       "scipy solve_ivp DOP853, orbits stacked, rtol 1e-10 atol 1e-12", adaptive=True, cost=20,
       rtol=1e-10, atol=1e-12),
]}


def _module(peer: Peer):
    return importlib.import_module(f"{__name__}.{peer.module}")


def available() -> dict[str, str | None]:
    """{peer name: None if it can run here, else a one-line reason it cannot}."""
    out: dict[str, str | None] = {}
    for name, peer in PEERS.items():
        try:
            reason = _module(peer).available()
        except Exception as exc:  # a broken peer module must not break the registry
            reason = f"{peer.module} failed to import: {type(exc).__name__}: {exc}"
        out[name] = reason
    return out


def runnable() -> list[str]:
    return [name for name, reason in available().items() if reason is None]


def get(name: str) -> Callable[..., PeerResult]:
    """run(y0, steps, dt, **options) for the named peer (its registry kwargs applied)."""
    try:
        peer = PEERS[name]
    except KeyError:
        raise KeyError(f"unknown peer {name!r}; known: {', '.join(PEERS)}") from None
    mod = _module(peer)
    reason = mod.available()
    if reason is not None:
        raise RuntimeError(f"peer {name} cannot run: {reason}")
    fn = getattr(mod, peer.function)

    def run(y0, steps, dt, **options):
        kw = dict(peer.kwargs)
        kw.update(options)
        res = fn(y0, steps, dt, **kw)
        res.info.setdefault("peer", name)
        return res

    run.__name__ = name.replace("-", "_")
    run.__doc__ = f"{peer.description}\n\n{fn.__doc__ or ''}"
    return run


def run(name: str, y0, steps: int, dt: float, **options) -> PeerResult:
    return get(name)(y0, steps, dt, **options)
