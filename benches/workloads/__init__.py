"""The benchmark workloads of benches/run.py, registered by name.

A workload is a function `fn(ctx: Context) -> dict` that measures something, prints its
tables (through `ctx`) and returns a JSON-able dict that run.py stores under
`bench.json["workloads"][name]`. Register it with the decorator:

    from workloads import register
    from workloads.common import Context

    @register("brouwer", "round-off growth over 10^6 periods", order=60)
    def brouwer(ctx: Context) -> dict:
        ...
        ctx.table(["method", "ns/step"], rows)
        tgt = ctx.target("error grows like t^1/2", value=..., limit=..., better="lower")
        return {"rows": rows, "targets": [tgt]}

`load()` imports the built-in modules (throughput, accuracy, memory) and then every
other module in this package (e.g. long_horizon.py, owned by the long-horizon engineer),
so a new workload needs no edit of run.py: drop a module here that calls `register`.
A module that fails to import is reported as one line and skipped.

Conventions (see common.py): G*M = 1, a = 1, e = 0.5 unless said, orbits from
peers.make_orbits, dt = P/1000; time keplerfast with `ctx.time_kf`, a peer with
`ctx.peer` (a missing peer is skipped with one line), targets with `ctx.target`.
"""

from __future__ import annotations

import importlib
import pkgutil
from dataclasses import dataclass
from typing import Any, Callable

__all__ = ["WORKLOADS", "Workload", "register", "load", "ordered"]


@dataclass(frozen=True)
class Workload:
    name: str
    fn: Callable[[Any], dict]
    description: str = ""
    order: int = 100          # position in the default run (lower first)


WORKLOADS: dict[str, Workload] = {}

BUILTIN_MODULES = ("throughput", "accuracy", "memory")


def register(name: str, description: str = "", order: int = 100):
    """Decorator: add `fn(ctx) -> dict` to WORKLOADS under `name` (a later one replaces)."""
    def deco(fn: Callable[[Any], dict]) -> Callable[[Any], dict]:
        WORKLOADS[name] = Workload(name, fn, description or (fn.__doc__ or "").strip().split("\n")[0],
                                   order)
        return fn
    return deco


_load_errors: dict[str, str] = {}
_loaded = False


def load() -> dict[str, str]:
    """Import the workload modules (once); return {module: one-line import error}."""
    global _loaded
    if _loaded:
        return dict(_load_errors)
    names = list(BUILTIN_MODULES)
    for info in pkgutil.iter_modules(__path__):
        if info.name not in names and info.name != "common" and not info.name.startswith("_"):
            names.append(info.name)
    for mod in names:
        try:
            importlib.import_module(f"{__name__}.{mod}")
        except Exception as exc:  # one broken module must not stop the others
            _load_errors[mod] = f"{type(exc).__name__}: {str(exc).strip().splitlines()[0] if str(exc).strip() else ''}"
    _loaded = True
    return dict(_load_errors)


def ordered() -> list[str]:
    """Registered workload names in their default order."""
    return [w.name for w in sorted(WORKLOADS.values(), key=lambda w: (w.order, w.name))]
