"""The `keplerfast` command (also `python -m keplerfast`): `demo`, `run`, `plot` and
`bench`, each with `--help` and examples. A user's mistake is reported as one line on
stderr, `keplerfast: error: ...`, naming the flag or file at fault and what was expected,
with exit status 2 and no traceback. The public interface behind it is described in the
project's docs (docs/api.md and docs/cli.md)."""

from __future__ import annotations

import argparse
import dataclasses
import importlib.util
import re
import subprocess
import sys
import textwrap
from pathlib import Path
from typing import Any, NoReturn, Sequence

import numpy as np

import keplerfast as kf

from . import _catalog, runfile
from ._display import view
from .simulation import Trajectory
from .systems import System

PROG = "keplerfast"
EXIT_USAGE = 2
EXIT_INTERRUPTED = 130
PLOT_KINDS = ("orbit", "energy", "potential", "phase")
INSTALL_PLOT = 'pip install "keplerfast[plot]" (in a source checkout: pip install ".[plot]")'


class UsageError(Exception):
    """A mistake in the command line or in the files it names."""


class _Parser(argparse.ArgumentParser):
    """argparse, but its complaints become a UsageError (one line, exit 2)."""

    def error(self, message: str) -> NoReturn:
        where = self.prog[len(PROG) :].strip()
        raise UsageError(f"{where}: {message}" if where else message)


def _systems() -> dict[str, type[System]]:
    """The exported systems by command-line name (`spherical-pendulum`)."""
    return {_catalog.cli_name(cls): cls for cls in _catalog.system_classes().values()}


def _flag(field: str) -> str:
    return "--" + field.replace("_", "-")


def _init_fields(cls: type[System]) -> list[dataclasses.Field[Any]]:
    return [f for f in dataclasses.fields(cls) if f.init]


def _required(f: dataclasses.Field[Any]) -> bool:
    return f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING


#: A value that starts with a minus sign and is a number or a list of numbers
#: (-1, -1e-3, -.5, -1,0,2, -inf): argparse would take it for an option.
_NEGATIVE_VALUE = re.compile(r"^-(\d|\.\d|inf|nan)[\w.,+\-]*$", re.IGNORECASE)


def _join_negative_values(argv: Sequence[str]) -> list[str]:
    """`--state -1,0` → `--state=-1,0`, so negative numbers work as values."""
    joined: list[str] = []
    for arg in argv:
        if joined and _NEGATIVE_VALUE.match(arg) and joined[-1].startswith("-") and "=" not in joined[-1] \
                and not _NEGATIVE_VALUE.match(joined[-1]) and joined[-1] != "--":
            joined[-1] = f"{joined[-1]}={arg}"
        else:
            joined.append(arg)
    return joined


def _floats(text: str) -> np.ndarray:
    try:
        return np.array([float(v) for v in text.replace(" ", "").split(",")])
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") from None


def _event(text: str) -> kf.Event:
    """`pericentre`, `apocentre` or `crossing:INDEX[:VALUE[:DIRECTION]]`."""
    kind, *rest = text.strip().split(":")
    if kind in ("pericentre", "apocentre") and not rest:
        return kf.Event(kind)
    if kind == "crossing" and 1 <= len(rest) <= 3:
        try:
            index = int(rest[0])
            value = float(rest[1]) if len(rest) > 1 else 0.0
            direction = int(rest[2]) if len(rest) > 2 else 0
            return kf.Event.crossing(index, value, direction)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(f"{text!r}: {exc}") from None
    raise argparse.ArgumentTypeError(
        f"expected pericentre, apocentre or crossing:INDEX[:VALUE[:DIRECTION]], got {text!r}"
    )


def _whole(text: str) -> int:
    """An integer, also written 1e6 or 1_000_000."""
    try:
        return int(text)
    except ValueError:
        pass
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if not value.is_integer():
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}")
    return int(value)


def _subparser(sub: Any, name: str, summary: str, description: str, examples: str) -> argparse.ArgumentParser:
    return sub.add_parser(
        name,
        help=summary,
        description="\n\n".join(textwrap.fill(part, 88) for part in description.split("\n\n")),
        epilog="example:\n" + examples,
        formatter_class=argparse.RawDescriptionHelpFormatter,
        allow_abbrev=False,
    )


def build_parser(run_system: str | None = None) -> argparse.ArgumentParser:
    """The whole command line; `run_system` specialises `run`'s options and help to one
    system (`keplerfast run two-body --help`)."""
    parser = _Parser(
        prog=PROG,
        description="Symplectic integration of the pendulums and the Kepler problem (Rust core).",
        epilog=(
            "examples:\n"
            "  keplerfast demo\n"
            "  keplerfast run kepler --elements 1,0.6,0,0,0,0 --dt 1e-3 --steps 1e6 --save-every 1000 -o orbit.npz\n"
            "  keplerfast plot orbit.npz --kind orbit -o orbit.png\n"
            "Each command has its own --help; the documentation's docs/cli.md and docs/api.md tell more."
        ),
        formatter_class=argparse.RawDescriptionHelpFormatter,
        allow_abbrev=False,
    )
    parser.add_argument("--version", action="version", version=f"{PROG} {kf.__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    _add_demo(sub)
    _add_run(sub, run_system)
    _add_plot(sub)
    _add_bench(sub)
    return parser


# --- demo ------------------------------------------------------------------------------


def _add_demo(sub: Any) -> None:
    from . import demo

    p = _subparser(
        sub,
        "demo",
        "integrate an eccentric Kepler orbit with every method and compare",
        "Integrate one Kepler orbit (GM = 1, a = 1) from pericentre with each method and print "
        "steps per second, the maximum relative energy and angular-momentum errors over every "
        "step, and the position error against the exact solution at the end.",
        "  keplerfast demo --steps 200000 --e 0.9 --methods leapfrog,yoshida4",
    )
    p.add_argument("--steps", type=_whole, default=demo.STEPS, help=f"steps per method (default {demo.STEPS:,})")
    p.add_argument("--e", type=float, default=demo.ECCENTRICITY, help=f"eccentricity, 0 <= e < 1 (default {demo.ECCENTRICITY})")
    p.add_argument(
        "--methods",
        type=lambda text: [m for m in text.split(",") if m],
        default=list(demo.METHODS),
        help=f"comma-separated methods (default {','.join(demo.METHODS)})",
    )
    p.set_defaults(handler=_cmd_demo)


def _cmd_demo(args: argparse.Namespace) -> int:
    from . import demo

    try:
        rows = demo.run(steps=args.steps, e=args.e, methods=args.methods)
    except (TypeError, ValueError) as exc:
        raise _reworded(exc, "demo", {"steps": "--steps", "e": "--e", "methods": "--methods"}) from None
    print(demo.format_table(rows, e=args.e))
    print(f"\nsteps/s: one orbit on one core, unmonitored (SIMD: {kf.simd_level()}); errors from a monitored run.")
    return 0


# --- run -------------------------------------------------------------------------------

#: Options that define a run; `--resume` takes them all from the checkpoint.
_RUN_DEFINITION = ("system", "state", "elements", "input", "method", "dt", "steps", "save_every",
                   "monitor", "checkpoint", "checkpoint_every", "t_eval", "event")

#: The library's argument names as the command line spells them.
_RUN_FLAGS = {"dt": "--dt", "steps": "--steps", "save_every": "--save-every", "method": "--method",
              "threads": "--threads", "checkpoint": "--checkpoint", "checkpoint_every": "--checkpoint-every",
              "out": "-o", "t_eval": "--t-eval", "events": "--event"}


_DOMAIN_WORDS = {"positive": "finite and > 0", "non_negative": "finite and >= 0", "finite": "any finite value"}


def _domains(cls: type[System]) -> dict[str, str]:
    """Each parameter's allowed values in words, from the core's table of systems."""
    from . import _core

    table = _core.system_table().get(cls.name, {})
    return {p["name"]: _DOMAIN_WORDS.get(p["domain"], p["domain"]) for p in table.get("params", [])}


def _layout(cls: type[System]) -> str:
    return ",".join(view(cls).state)


def _parameters_in_words(cls: type[System]) -> str:
    parts = []
    for f in _init_fields(cls):
        if _required(f):
            parts.append(f"{_flag(f.name)} (required)")
        else:
            parts.append(f"{_flag(f.name)} (default {'none' if f.default is None else f.default})")
    return ", ".join(parts)


def _systems_table() -> str:
    lines = ["systems (keplerfast run SYSTEM --help shows one):"]
    for name, cls in sorted(_systems().items()):
        lines.append(f"  {name:<19} state {_layout(cls)}")
        lines.append(f"  {'':<19} {_parameters_in_words(cls)}")
    return "\n".join(lines)


def _add_run(sub: Any, run_system: str | None) -> None:
    systems = _systems()
    cls = systems.get(run_system) if run_system is not None else None
    if cls is None:
        about = ("Integrate a system and write its saved states, final states, statuses, energy and "
                 "angular-momentum errors and the run's metadata to an .npz, or to a Zarr store when "
                 "the output path ends in .zarr (the zarr extra). Negative numbers work as values "
                 "(--state -1,0 or --state=-1,0).")
        examples = (
            "  keplerfast run kepler --gm 1 --elements 1,0.6,0.1,0,0,0 --dt 1e-3 --steps 1e6 \\\n"
            "      --save-every 1000 --monitor --checkpoint run.ckpt --checkpoint-every 100000 -o orbit.npz\n"
            "  keplerfast run simple-pendulum --length 2 --state -1,0 --dt 1e-3 --steps 1e5 --save-every 10 -o p.npz\n"
            "  keplerfast run --resume run.ckpt -o orbit.npz"
        )
    else:
        v = view(cls)
        about = (f"Integrate the {v.title} ({run_system}) and write the run to an .npz, or to a Zarr store "
                 f"when the output path ends in .zarr. Its state has {cls.dim} values, "
                 f"{_layout(cls)}. Its parameters: {_parameters_in_words(cls)}.")
        first = ",".join(["1"] + ["0"] * (cls.dim - 1))
        required = " ".join(f"{_flag(f.name)} 1" for f in _init_fields(cls) if _required(f))
        examples = f"  keplerfast run {run_system} {required + ' ' if required else ''}--state {first} --dt 1e-3 " \
                   f"--steps 1e4 --save-every 10 -o run.npz"
    p = _subparser(sub, "run", "integrate a system from given initial conditions and write the run to a file",
                   about, examples)
    if cls is None:
        p.epilog = _systems_table() + "\n\n" + (p.epilog or "")
    p.add_argument("system", nargs="?", choices=sorted(systems), metavar="SYSTEM",
                   help="the system to integrate: " + ", ".join(sorted(systems)))
    owners: dict[str, list[str]] = {}
    for name, c in systems.items():
        for f in _init_fields(c):
            owners.setdefault(f.name, []).append(name)
    if cls is None:
        params = p.add_argument_group("system parameters (keplerfast run SYSTEM --help: which are required)")
        for field, names in owners.items():
            params.add_argument(_flag(field), dest=f"param_{field}", type=float, metavar="X", help="of " + ", ".join(names))
    else:
        params = p.add_argument_group(f"parameters of {run_system}")
        domains = _domains(cls)
        for f in _init_fields(cls):
            default = "required" if _required(f) else f"default {'none' if f.default is None else f.default}"
            allowed = domains.get(f.name)
            params.add_argument(_flag(f.name), dest=f"param_{f.name}", type=float, metavar="X",
                                help=default + (f"; {allowed}" if allowed else ""))
    initial = p.add_argument_group("initial conditions (one of)").add_mutually_exclusive_group()
    state_help = ("one state: " + (f"{cls.dim} values {_layout(cls)}" if cls is not None
                                    else "the system's state vector (x,y,z,vx,vy,vz for kepler)"))
    initial.add_argument("--state", type=_floats, metavar=_layout(cls) if cls is not None else "V,V,...",
                         help=state_help)
    if cls is None or view(cls).from_elements is not None:
        initial.add_argument("--elements", type=_floats, metavar="A,E,I,RAAN,ARGP,NU",
                             help="kepler only: semi-major axis, eccentricity, angles in radians")
    initial.add_argument("--input", type=Path, metavar="FILE",
                         help="a batch of states (n, dim) of real numbers, from .npy or .csv")
    run = p.add_argument_group("integration")
    run.add_argument("--method", help="integration method (default yoshida4; an unknown one lists the valid ones)")
    run.add_argument("--dt", type=float, help="time step (negative integrates backwards)")
    run.add_argument("--steps", type=_whole, help="number of steps")
    run.add_argument("--save-every", type=_whole, help="keep the state every K steps (default: first and last)")
    run.add_argument("--monitor", action="store_true", default=None,
                     help="track each orbit's maximum errors at every step")
    run.add_argument("--threads", type=_whole, help="threads (default: all cores; results do not depend on it)")
    run.add_argument("--checkpoint", type=Path, metavar="PATH", help="write a checkpoint here as the run goes")
    run.add_argument("--checkpoint-every", type=_whole, metavar="K", help="checkpoint every K steps")
    run.add_argument("--resume", type=Path, metavar="PATH", help="finish the run checkpointed at PATH")
    # Events and chosen output times (see docs/events.md).
    run.add_argument("--t-eval", type=_floats, metavar="T,T,...",
                     help="keep the states at exactly these times instead of every K steps (not with --save-every)")
    run.add_argument("--event", type=_event, action="append", metavar="KIND",
                     help="record events: pericentre, apocentre, or crossing:INDEX[:VALUE[:DIRECTION]] "
                          "(component INDEX of the state through VALUE, default 0; DIRECTION +1, -1 or 0); repeatable")
    run.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                     help="progress bar (default: when stdout is a terminal and tqdm is installed)")
    p.add_argument("-o", "--output", type=Path, required=True, metavar="OUT",
                   help="the output: an .npz file, or a Zarr store (a directory) ending in .zarr")
    p.set_defaults(handler=_cmd_run)


def _reworded(exc: Exception, where: str, flags: dict[str, str]) -> UsageError:
    """The library's message with its argument name replaced by the flag that set it
    (`dt: must be non-zero` → `run: --dt: must be non-zero`)."""
    text = " ".join(str(exc).split())
    name, sep, rest = text.partition(": ")
    if sep and name in flags:
        return UsageError(f"{where}: {flags[name]}: {rest}")
    return UsageError(f"{where}: {text}")


def _build_system(args: argparse.Namespace) -> System:
    name = args.system
    cls = _systems()[name]
    fields = {f.name: f for f in _init_fields(cls)}
    where = f"run {name}"
    given = {k[len("param_") :]: v for k, v in vars(args).items() if k.startswith("param_") and v is not None}
    stray = sorted(set(given) - set(fields))
    if stray:
        raise UsageError(f"{where}: {', '.join(_flag(s) for s in stray)} does not apply to {name} "
                         f"(its parameters: {', '.join(_flag(f) for f in fields)})")
    missing = [f for f, spec in fields.items() if f not in given and _required(spec)]
    if missing:
        raise UsageError(f"{where}: {' and '.join(_flag(m) for m in missing)} "
                         f"{'is' if len(missing) == 1 else 'are'} required (no default)")
    try:
        return cls(**given)
    except (TypeError, ValueError) as exc:
        raise _reworded(exc, where, {f: f"{_flag(f)} {given[f]:g}" for f in given}) from None


def _initial_states(args: argparse.Namespace, system: System) -> tuple[np.ndarray, str]:
    """The initial states and the flag they came from."""
    where, layout = f"run {args.system}", _layout(type(system))
    if args.state is not None:
        if len(args.state) != system.dim:
            raise UsageError(f"{where}: --state takes {system.dim} comma-separated values ({layout}), "
                             f"got {len(args.state)}")
        return args.state, "--state"
    from_elements = view(system).from_elements
    if getattr(args, "elements", None) is not None:
        if from_elements is None:
            raise UsageError(f"{where}: --elements is for kepler; give {args.system} a --state or an --input file")
        if len(args.elements) != 6:
            raise UsageError(f"{where}: --elements takes 6 values (a,e,inclination,raan,arg_peri,true_anomaly), "
                             f"got {len(args.elements)}")
        try:
            return from_elements(system, args.elements), "--elements"
        except (TypeError, ValueError) as exc:
            raise UsageError(f"{where}: --elements: {' '.join(str(exc).split())}") from None
    if args.input is not None:
        return _read_states(args.input, system, where), "--input"
    raise UsageError(f"{where}: give the initial conditions: --state {layout}, "
                     + ("--elements or --input FILE" if from_elements is not None else "or --input FILE"))


def _read_states(path: Path, system: System, where: str) -> np.ndarray:
    """States `(n, dim)` (or one `(dim,)`) of real numbers from a .npy or .csv file."""
    flag = f"{where}: --input {path}"
    if not path.exists():
        raise UsageError(f"{flag}: no such file")
    if path.is_dir():
        raise UsageError(f"{flag}: is a directory; expected a .npy or .csv file")
    suffix = path.suffix.lower()
    if suffix == ".npy":
        try:
            data = np.load(path, allow_pickle=False)
        except (ValueError, OSError, EOFError):
            raise UsageError(f"{flag}: not a .npy array of numbers (a damaged file, or one holding Python objects)") from None
        if not isinstance(data, np.ndarray):
            raise UsageError(f"{flag}: an .npz archive; expected one .npy array of states")
    elif suffix in (".csv", ".txt"):
        try:
            data = np.loadtxt(path, delimiter=",", ndmin=2)
        except ValueError:
            raise UsageError(f"{flag}: expected rows of {system.dim} comma-separated numbers") from None
    else:
        raise UsageError(f"{flag}: expected a .npy or .csv file")
    if data.dtype.fields is not None or data.dtype.kind not in "fiu":
        what = {"b": "booleans", "c": "complex numbers", "U": "strings", "S": "bytes", "V": "records",
                "O": "objects", "M": "dates", "m": "time spans"}.get(data.dtype.kind, f"dtype {data.dtype}")
        if data.dtype.fields is not None:
            what = "records (a structured array)"
        raise UsageError(f"{flag}: holds {what}; expected real numbers, states of shape (n, {system.dim})")
    if data.ndim not in (1, 2) or data.shape[-1] != system.dim or data.size == 0:
        raise UsageError(f"{flag}: expected states of shape (n, {system.dim}) ({_layout(type(system))}), "
                         f"got shape {data.shape}")
    if not np.isfinite(data).all():
        bad = np.argwhere(~np.isfinite(np.atleast_2d(data)))[0]
        raise UsageError(f"{flag}: every value must be finite; row {bad[0]}, column {bad[1]} is not")
    return data.astype(np.float64)


def _want_progress(flag: bool | None) -> bool:
    if flag is not None:
        return flag
    return sys.stdout.isatty() and importlib.util.find_spec("tqdm") is not None


def _writable(path: Path, option: str) -> None:
    """Checks, before any work, that an output file can go where it is asked to."""
    directory = path.parent
    if not directory.is_dir():
        raise UsageError(f"{option} {path}: the directory {directory} does not exist")
    if path.is_dir() and path.suffix != ".zarr":
        raise UsageError(f"{option} {path}: is a directory")


def _is_store(path: Path) -> bool:
    return path.suffix == ".zarr"


def _cmd_run(args: argparse.Namespace) -> int:
    _writable(args.output, "run: -o")
    progress = _want_progress(args.progress)
    if args.resume is not None:
        given = [name for name in _RUN_DEFINITION if getattr(args, name, None) is not None]
        given += [k for k, v in vars(args).items() if k.startswith("param_") and v is not None]
        if given:
            options = ", ".join(g if g == "system" else _flag(g.removeprefix("param_")) for g in given)
            raise UsageError(f"run: --resume takes the run from its checkpoint; drop {options}")
        if not args.resume.exists():
            raise UsageError(f"run: --resume {args.resume}: no such checkpoint")
        from .checkpoint import read_file

        try:
            meta, _ = read_file(args.resume)
            into = meta.get("store", {}).get("path")
            if into is not None and Path(into).absolute() != args.output.absolute():
                raise UsageError(f"run: --resume {args.resume} continues the run into its store {into}; give -o {into}")
            traj = kf.resume(args.resume, progress=progress, threads=args.threads)
        except (TypeError, ValueError) as exc:
            raise _reworded(exc, f"run: --resume {args.resume}", {"threads": "--threads"}) from None
        run = meta.get("run", {})
        settings = {"requested_steps": run.get("steps"), "save_every": run.get("save_every"),
                    "monitor": meta.get("simulation", {}).get("monitor"), "resumed_from": str(args.resume),
                    "checkpoint": str(args.resume)}
    else:
        if args.system is None:
            raise UsageError(f"run: name a system ({', '.join(sorted(_systems()))}) or give --resume PATH")
        where = f"run {args.system}"
        missing = [flag for flag, value in (("--dt", args.dt), ("--steps", args.steps)) if value is None]
        if missing:
            raise UsageError(f"{where}: {' and '.join(missing)} {'is' if len(missing) == 1 else 'are'} required")
        system = _build_system(args)
        y0, source = _initial_states(args, system)
        method = args.method or "yoshida4"
        if method not in system.methods:
            raise UsageError(f"{where}: --method {method}: not a method of {args.system}; "
                             f"valid methods are {', '.join(system.methods)}")
        try:
            traj = kf.integrate(
                system, y0, args.dt, args.steps, method, args.save_every, progress,
                monitor=bool(args.monitor), threads=args.threads,
                checkpoint=args.checkpoint, checkpoint_every=args.checkpoint_every,
                out=args.output if _is_store(args.output) else None,
                t_eval=args.t_eval, events=args.event,
            )
        except (TypeError, ValueError) as exc:
            if "max_output_bytes" in str(exc):
                raise UsageError(f"{where}: {' '.join(str(exc).split())}; or write to an output ending in .zarr") from None
            raise _reworded(exc, where, {**_RUN_FLAGS, "y0": source}) from None
        settings = {"requested_steps": args.steps, "save_every": args.save_every, "monitor": bool(args.monitor),
                    "resumed_from": None, "checkpoint": None if args.checkpoint is None else str(args.checkpoint)}
    metadata = runfile.metadata(traj, threads=args.threads, **settings)
    if not _is_store(args.output):
        runfile.write(args.output, traj, metadata)
    print(_summary(args.output, traj, metadata))
    if traj.interrupted:
        print(f"{PROG}: interrupted at step {traj.steps:,}; {args.output} holds the run so far", file=sys.stderr)
        return EXIT_INTERRUPTED
    return 0


def _summary(path: Path, traj: Trajectory, metadata: dict[str, Any]) -> str:
    n = int(np.prod(metadata["batch_shape"], dtype=np.int64))
    statuses = np.atleast_1d(np.asarray(traj.status))
    stopped = int(np.sum(statuses != "ok"))
    line = (f"wrote {path}: {metadata['system']}, {traj.method}, {n:,} orbit(s), {traj.steps:,} steps of "
            f"dt = {traj.dt:g}, {traj.y.shape[-2]:,} saved states")
    if stopped:
        line += f"; {stopped:,} stopped early ({', '.join(sorted(set(statuses[statuses != 'ok'])))})"
    if traj.max_energy_error is not None:
        line += f"; max |dE/E0| over every step = {float(np.nanmax(traj.max_energy_error)):.3e}"
    if traj.events is not None and traj.events.kinds:
        line += f"; {len(traj.events):,} events ({', '.join(e.label() for e in traj.events.kinds)})"
    return line


# --- plot ------------------------------------------------------------------------------


def _add_plot(sub: Any) -> None:
    p = _subparser(
        sub,
        "plot",
        "draw pictures from run files",
        "Draw a picture from `keplerfast run` output (.npz or .zarr): the orbit in its plane with "
        "the fitted conic (orbit; Kepler systems), the relative energy error against time, one "
        "colour per file (energy), the effective potential with the energy level and turning "
        "points (potential; spherical pendulum and Kepler systems), or a pendulum's phase "
        "portrait (phase). Default: energy for several files, else phase for the pendulums and "
        f"orbit for the Kepler systems. Needs matplotlib: {INSTALL_PLOT}.",
        "  keplerfast plot leapfrog.npz yoshida4.npz --kind energy -o energy.png",
    )
    p.add_argument("files", nargs="+", type=Path, metavar="FILE", help="output of keplerfast run (.npz or .zarr)")
    p.add_argument("--kind", choices=PLOT_KINDS, help="what to draw")
    p.add_argument("--orbit", type=_whole, default=0, metavar="INDEX", help="which orbit of a batch (flat index, default 0)")
    p.add_argument("--dpi", type=_whole, default=120, help="resolution (default 120)")
    p.add_argument("-o", "--output", type=Path, required=True, metavar="OUT.png",
                   help="the picture file (.png, .pdf, .svg, ...)")
    p.set_defaults(handler=_cmd_plot)


def read_run(path: Path) -> tuple[Trajectory, dict[str, Any]]:
    """The Trajectory and metadata of a run file (.npz) or store (.zarr)."""
    if path.suffix == ".zarr" or (path.is_dir() and (path / "zarr.json").exists()):
        from . import store

        return store.read(path)
    return runfile.read(path)


def _systems_with(kind: str) -> str:
    from . import plot

    names = [name for name, cls in sorted(_systems().items()) if kind in plot.kinds(cls)]
    return " and ".join([", ".join(names[:-1]), names[-1]] if len(names) > 1 else names)


def _cmd_plot(args: argparse.Namespace) -> int:
    try:
        from . import plot

        plot._axes(None)
        from matplotlib.figure import Figure
    except ImportError:
        raise UsageError(f"plot: needs matplotlib: {INSTALL_PLOT}") from None
    _writable(args.output, "plot: -o")
    formats = Figure().canvas.get_supported_filetypes()
    suffix = args.output.suffix.lower().lstrip(".")
    if suffix not in formats:
        raise UsageError(f"plot: -o {args.output}: cannot write .{suffix or ' (no extension)'} pictures; "
                         f"use one of {', '.join('.' + f for f in sorted(formats))}")
    runs = []
    for path in args.files:
        try:
            runs.append((path, read_run(path)[0]))
        except ValueError as exc:
            raise UsageError(f"plot: {' '.join(str(exc).split())}") from None
    if args.kind is None:
        kind = "energy" if len(runs) > 1 else plot.kinds(runs[0][1].system)[0]
    else:
        kind = args.kind
    if kind != "energy" and len(runs) > 1:
        raise UsageError(f"plot: --kind {kind} draws one file, got {len(runs)} (--kind energy compares several)")
    for path, traj in runs:
        if kind not in plot.kinds(traj.system):
            raise UsageError(f"plot: --kind {kind} is drawn for {_systems_with(kind)} runs; {path} is a "
                             f"{_catalog.cli_name(type(traj.system))} run (its kinds: {', '.join(plot.kinds(traj.system))})")
    traj = runs[0][1]
    count = plot.n_orbits(traj)
    if not 0 <= args.orbit < count:
        which = "--orbit 0" if count == 1 else f"--orbit 0 to {count - 1}"
        raise UsageError(f"plot: --orbit {args.orbit}: {runs[0][0]} holds {count:,} orbit{'s' if count != 1 else ''} ({which})")
    if kind == "energy":
        fig = plot.energy_error([t for _, t in runs])
    else:
        draw = {"orbit": plot.orbit, "potential": plot.effective_potential, "phase": plot.phase_portrait}[kind]
        try:
            fig = draw(traj, index=args.orbit)
        except ValueError as exc:
            raise UsageError(f"plot: --kind {kind} of {runs[0][0]}: {' '.join(str(exc).split()).removeprefix('traj: ')}") from None
    fig.savefig(args.output, dpi=args.dpi)
    print(f"wrote {args.output}")
    return 0


# --- bench -----------------------------------------------------------------------------


def _add_bench(sub: Any) -> None:
    p = _subparser(
        sub,
        "bench",
        "run the benchmark harness benches/run.py (source checkout only)",
        "Run benches/run.py of the keplerfast source tree with the arguments that follow "
        "`bench` (write `keplerfast bench -- --help` for the harness's own options).",
        "  keplerfast bench -- --help",
    )
    p.set_defaults(handler=_cmd_bench)


def bench_script() -> Path | None:
    """benches/run.py of the source tree this package runs from, or of the current
    directory; None when neither has one."""
    package_root = Path(kf.__file__).resolve().parents[2]
    for root in (package_root, Path.cwd()):
        script = root / "benches" / "run.py"
        if script.is_file():
            return script
    return None


def _cmd_bench(args: argparse.Namespace) -> int:
    script = bench_script()
    if script is None:
        raise UsageError("bench: benches/run.py not found; the benchmarks ship with the source tree "
                         "(run keplerfast bench from a checkout of keplerfast)")
    passthrough = list(args.passthrough)
    if passthrough[:1] == ["--"]:
        passthrough = passthrough[1:]
    return subprocess.call([sys.executable, str(script), *passthrough], cwd=script.parent.parent)


# --- entry point -----------------------------------------------------------------------


def _run_system(argv: Sequence[str]) -> str | None:
    """The system named after `run` (its first positional argument), if any."""
    if not argv or argv[0] != "run":
        return None
    systems = _systems()
    return next((a for a in argv[1:] if a in systems), None)


def _unrecognized(args: argparse.Namespace, extra: Sequence[str]) -> str:
    if args.command == "run" and args.system is not None:
        fields = [f.name for f in _init_fields(_systems()[args.system])]
        others = {_flag(f.name) for c in _systems().values() for f in _init_fields(c)}
        stray = [e.split("=")[0] for e in extra if e.split("=")[0] in others]
        if any(e.split("=")[0] == "--elements" for e in extra):
            return f"run {args.system}: --elements is for kepler; give {args.system} a --state or an --input file"
        if stray:
            return (f"run {args.system}: {', '.join(stray)} does not apply to {args.system} "
                    f"(its parameters: {', '.join(_flag(f) for f in fields)})")
    return f"{args.command}: unrecognized arguments: {' '.join(extra)}"


def _one_line(exc: BaseException) -> str:
    if isinstance(exc, OSError) and exc.strerror and exc.filename:
        return f"{exc.filename}: {exc.strerror.lower()}"
    if isinstance(exc, MemoryError):
        return f"not enough memory for this run ({exc or 'allocation failed'}); integrate fewer orbits or save fewer states"
    return " ".join(str(exc).split())


def main(argv: Sequence[str] | None = None) -> int:
    """The console script `keplerfast`; returns the exit status."""
    args_list = _join_negative_values(sys.argv[1:] if argv is None else argv)
    try:
        parser = build_parser(_run_system(args_list))
        # Unknown arguments are the harness's for `bench` and a mistake for the rest.
        args, extra = parser.parse_known_args(args_list)
        if args.command == "bench":
            args.passthrough = extra
        elif extra:
            raise UsageError(_unrecognized(args, extra))
        return int(args.handler(args))
    except (UsageError, ValueError, TypeError, OSError, ImportError, MemoryError) as exc:
        # UsageError: the command line and its files; ValueError/TypeError: the library's
        # input checks (each names its argument); OSError: files the system refused;
        # ImportError: a missing optional extra; MemoryError: a run too big for the machine.
        print(f"{PROG}: error: {_one_line(exc)}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
