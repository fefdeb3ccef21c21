"""The `keplerfast` command (also `python -m keplerfast`): `demo`, `run`, `plot` and
`bench`. A user's mistake is reported as one line on stderr, `keplerfast: error: ...`,
with exit status 2 and no traceback."""

from __future__ import annotations

import argparse
import dataclasses
import importlib.util
import json
import os
import subprocess
import sys
import textwrap
import zipfile
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, NoReturn, Sequence

import numpy as np

import keplerfast as kf

from . import _catalog
from .checkpoint import atomic_file
from .simulation import Trajectory
from .systems import System

PROG = "keplerfast"
EXIT_USAGE = 2
EXIT_INTERRUPTED = 130
OUTPUT_FORMAT = "keplerfast-run"
OUTPUT_VERSION = 1
PLOT_KINDS = ("orbit", "energy", "potential", "phase")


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


def _floats(count: int | None = None) -> Any:
    def parse(text: str) -> np.ndarray:
        try:
            values = np.array([float(v) for v in text.replace(" ", "").split(",")])
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") from None
        if count is not None and len(values) != count:
            raise argparse.ArgumentTypeError(f"expected {count} comma-separated numbers, got {len(values)}")
        return values

    return parse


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
        description=textwrap.fill(description, 88),
        epilog="example:\n" + examples,
        formatter_class=argparse.RawDescriptionHelpFormatter,
        allow_abbrev=False,
    )


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog=PROG,
        description="Symplectic integration of the pendulums and the Kepler problem (Rust core).",
        epilog=(
            "examples:\n"
            "  keplerfast demo\n"
            "  keplerfast run kepler --elements 1,0.6,0,0,0,0 --dt 1e-3 --steps 1e6 --save-every 1000 -o orbit.npz\n"
            "  keplerfast plot orbit.npz --kind orbit -o orbit.png\n"
            "Each command has its own --help."
        ),
        formatter_class=argparse.RawDescriptionHelpFormatter,
        allow_abbrev=False,
    )
    parser.add_argument("--version", action="version", version=f"{PROG} {kf.__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    _add_demo(sub)
    _add_run(sub)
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

    rows = demo.run(steps=args.steps, e=args.e, methods=args.methods)
    print(demo.format_table(rows, e=args.e))
    print(f"\nsteps/s: one orbit on one core, unmonitored (SIMD: {kf.simd_level()}); errors from a monitored run.")
    return 0


# --- run -------------------------------------------------------------------------------

#: Options that define a run; `--resume` takes them all from the checkpoint.
_RUN_DEFINITION = ("system", "state", "elements", "input", "method", "dt", "steps", "save_every",
                   "monitor", "checkpoint", "checkpoint_every")


def _add_run(sub: Any) -> None:
    systems = _systems()
    p = _subparser(
        sub,
        "run",
        "integrate a system from given initial conditions and write an .npz",
        "Integrate a system and write one .npz holding t, y, final, status, the energy and "
        "angular-momentum errors, the monitored maxima and the run's metadata as JSON "
        "(arrays load with numpy.load; metadata: json.loads(str(f['metadata']))). A value "
        "starting with a minus sign is written --state=-1,0.",
        "  keplerfast run kepler --gm 1 --elements 1,0.6,0.1,0,0,0 --dt 1e-3 --steps 1e6 \\\n"
        "      --save-every 1000 --monitor --checkpoint run.ckpt --checkpoint-every 100000 -o orbit.npz\n"
        "  keplerfast run simple-pendulum --length 2 --state 3,0 --dt 1e-3 --steps 1e5 --save-every 10 -o p.npz\n"
        "  keplerfast run --resume run.ckpt -o orbit.npz",
    )
    p.add_argument("system", nargs="?", choices=sorted(systems), help="the system to integrate")
    owners: dict[str, list[str]] = {}
    for name, cls in systems.items():
        for f in dataclasses.fields(cls):
            if f.init:
                owners.setdefault(f.name, []).append(name)
    params = p.add_argument_group("system parameters (default: the system's own)")
    for field, names in owners.items():
        params.add_argument(f"--{field.replace('_', '-')}", dest=f"param_{field}", type=float, metavar="X",
                            help="of " + ", ".join(names))
    initial = p.add_argument_group("initial conditions (one of)").add_mutually_exclusive_group()
    initial.add_argument("--state", type=_floats(), metavar="V,V,...",
                         help="one state, the system's state vector (e.g. x,y,z,vx,vy,vz for kepler)")
    initial.add_argument("--elements", type=_floats(6), metavar="A,E,I,RAAN,ARGP,NU",
                         help="kepler only: semi-major axis, eccentricity, angles in radians")
    initial.add_argument("--input", type=Path, metavar="FILE", help="a batch of states (n, dim) from .npy or .csv")
    run = p.add_argument_group("integration")
    run.add_argument("--method", help="integration method (default yoshida4)")
    run.add_argument("--dt", type=float, help="time step (negative integrates backwards)")
    run.add_argument("--steps", type=_whole, help="number of steps")
    run.add_argument("--save-every", type=_whole, help="keep the state every K steps (default: first and last)")
    run.add_argument("--monitor", action="store_true", default=None,
                     help="track each orbit's maximum errors at every step")
    run.add_argument("--threads", type=_whole, help="threads (default: all cores; results do not depend on it)")
    run.add_argument("--checkpoint", type=Path, metavar="PATH", help="write a checkpoint here as the run goes")
    run.add_argument("--checkpoint-every", type=_whole, metavar="K", help="checkpoint every K steps")
    run.add_argument("--resume", type=Path, metavar="PATH", help="finish the run checkpointed at PATH")
    run.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                     help="progress bar (default: when stdout is a terminal and tqdm is installed)")
    p.add_argument("-o", "--output", type=Path, required=True, metavar="OUT.npz", help="the output file")
    p.set_defaults(handler=_cmd_run)


def _build_system(args: argparse.Namespace) -> System:
    name = args.system
    cls = _systems()[name]
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    given = {k[len("param_") :]: v for k, v in vars(args).items() if k.startswith("param_") and v is not None}
    stray = sorted(set(given) - set(fields))
    if stray:
        own = ", ".join("--" + f.replace("_", "-") for f in fields)
        raise UsageError(f"run: {', '.join('--' + s.replace('_', '-') for s in stray)} does not apply to {name} "
                         f"(its parameters: {own})")
    missing = [f for f, spec in fields.items() if f not in given
               and spec.default is dataclasses.MISSING and spec.default_factory is dataclasses.MISSING]
    if missing:
        raise UsageError(f"run: {name} needs {', '.join('--' + m.replace('_', '-') for m in missing)}")
    return cls(**given)


def _initial_states(args: argparse.Namespace, system: System) -> np.ndarray:
    if args.state is not None:
        return args.state
    if args.elements is not None:
        if not isinstance(system, kf.Kepler):
            raise UsageError(f"run: --elements is for kepler; give {args.system} a --state or an --input file")
        return kf.state_from_elements(system.gm, *args.elements)
    if args.input is not None:
        return _read_states(args.input)
    raise UsageError("run: give the initial conditions: --state, --elements or --input")


def _read_states(path: Path) -> np.ndarray:
    suffix = path.suffix.lower()
    if suffix == ".npy":
        try:
            return np.load(path, allow_pickle=False)
        except ValueError as exc:
            raise UsageError(f"run: --input {path}: not a numeric .npy array ({exc})") from None
    if suffix in (".csv", ".txt"):
        try:
            return np.loadtxt(path, delimiter=",", ndmin=2)
        except ValueError as exc:
            raise UsageError(f"run: --input {path}: expected rows of comma-separated numbers ({exc})") from None
    raise UsageError(f"run: --input {path}: expected a .npy or .csv file")


def _want_progress(flag: bool | None) -> bool:
    if flag is not None:
        return flag
    return sys.stdout.isatty() and importlib.util.find_spec("tqdm") is not None


def _writable(path: Path, option: str) -> None:
    """Checks, before any work, that an output file can go where it is asked to."""
    directory = path.parent
    if not directory.is_dir():
        raise UsageError(f"{option} {path}: the directory {directory} does not exist")
    if path.is_dir():
        raise UsageError(f"{option} {path}: is a directory")


def _cmd_run(args: argparse.Namespace) -> int:
    _writable(args.output, "run: -o")
    progress = _want_progress(args.progress)
    if args.resume is not None:
        given = [name for name in _RUN_DEFINITION if getattr(args, name) is not None]
        given += [k for k, v in vars(args).items() if k.startswith("param_") and v is not None]
        if given:
            options = ", ".join(g if g == "system" else "--" + g.removeprefix("param_").replace("_", "-") for g in given)
            raise UsageError(f"run: --resume takes the run from its checkpoint; drop {options}")
        from .checkpoint import read_file

        meta, _ = read_file(args.resume)
        traj = kf.resume(args.resume, progress=progress, threads=args.threads)
        run = meta.get("run", {})
        settings = {"requested_steps": run.get("steps"), "save_every": run.get("save_every"),
                    "monitor": meta.get("simulation", {}).get("monitor"), "resumed_from": str(args.resume),
                    "checkpoint": str(args.resume)}
    else:
        if args.system is None:
            raise UsageError(f"run: name a system ({', '.join(sorted(_systems()))}) or give --resume PATH")
        if args.dt is None or args.steps is None:
            raise UsageError("run: --dt and --steps are required")
        system = _build_system(args)
        y0 = _initial_states(args, system)
        traj = kf.integrate(
            system, y0, args.dt, args.steps, args.method or "yoshida4", args.save_every, progress,
            monitor=bool(args.monitor), threads=args.threads,
            checkpoint=args.checkpoint, checkpoint_every=args.checkpoint_every,
        )
        settings = {"requested_steps": args.steps, "save_every": args.save_every, "monitor": bool(args.monitor),
                    "resumed_from": None, "checkpoint": None if args.checkpoint is None else str(args.checkpoint)}
    metadata = _metadata(traj, threads=args.threads, **settings)
    write_output(args.output, traj, metadata)
    print(_summary(args.output, traj, metadata))
    if traj.interrupted:
        print(f"{PROG}: interrupted at step {traj.steps:,}; {args.output} holds the run so far", file=sys.stderr)
        return EXIT_INTERRUPTED
    return 0


def _metadata(traj: Trajectory, **settings: Any) -> dict[str, Any]:
    record = _catalog.to_record(traj.system)
    return {
        "format": OUTPUT_FORMAT,
        "format_version": OUTPUT_VERSION,
        "keplerfast": kf.__version__,
        "system": _catalog.cli_name(type(traj.system)),
        "system_class": record["class"],
        "parameters": record["parameters"],
        "method": traj.method,
        "dt": traj.dt,
        "steps": traj.steps,
        "batch_shape": list(np.shape(traj.final)[:-1]),
        "interrupted": traj.interrupted,
        "simd_level": kf.simd_level(),
        "created_utc": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        **settings,
    }


def write_output(path: Path, traj: Trajectory, metadata: dict[str, Any]) -> None:
    """Writes a run's arrays and metadata to one .npz, atomically."""
    arrays: dict[str, Any] = {
        "t": traj.t,
        "y": traj.y,
        "final": traj.final,
        "status": np.asarray(traj.status),
        "stop_step": np.asarray(traj.stop_step),
        "energy_error": traj.energy_error(),
        "metadata": np.array(json.dumps(metadata)),
    }
    if traj.system.conserved_momentum(traj.y[..., :1, :]) is not None:
        arrays["angular_momentum_error"] = traj.angular_momentum_error()
    if traj.max_energy_error is not None:
        arrays["max_energy_error"] = np.asarray(traj.max_energy_error)
        arrays["max_angular_momentum_error"] = np.asarray(traj.max_angular_momentum_error)
    with atomic_file(Path(path)) as f:
        np.savez(f, **arrays)


def read_output(path: str | os.PathLike[str]) -> tuple[Trajectory, dict[str, Any]]:
    """The Trajectory and metadata of a `keplerfast run` output file."""
    try:
        with np.load(path, allow_pickle=False) as f:
            arrays = {k: f[k] for k in f.files}
        metadata = json.loads(str(arrays["metadata"]))
    except (ValueError, KeyError, zipfile.BadZipFile, EOFError) as exc:
        raise ValueError(f"{path}: not a keplerfast run output ({exc})") from None
    if not isinstance(metadata, dict) or metadata.get("format") != OUTPUT_FORMAT:
        raise ValueError(f"{path}: not a keplerfast run output (no {OUTPUT_FORMAT} metadata)")
    system = _catalog.from_record({"class": metadata["system_class"], "parameters": metadata["parameters"]})

    def scalar_or_array(a: np.ndarray | None, kind: type) -> Any:
        return None if a is None else (kind(a) if a.ndim == 0 else a)

    traj = Trajectory(
        system=system,
        method=metadata["method"],
        dt=metadata["dt"],
        t=arrays["t"],
        y=arrays["y"],
        final=arrays["final"],
        status=scalar_or_array(arrays["status"], str),
        steps=metadata["steps"],
        stop_step=scalar_or_array(arrays["stop_step"], int),
        max_energy_error=scalar_or_array(arrays.get("max_energy_error"), float),
        max_angular_momentum_error=scalar_or_array(arrays.get("max_angular_momentum_error"), float),
        interrupted=metadata["interrupted"],
    )
    return traj, metadata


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
    return line


# --- plot ------------------------------------------------------------------------------


def _add_plot(sub: Any) -> None:
    p = _subparser(
        sub,
        "plot",
        "draw pictures from run output files",
        "Draw a picture from `keplerfast run` output: the orbit in its plane with the fitted "
        "conic (orbit), the relative energy error against time, one line per file (energy), "
        "the effective potential with the energy level and turning points (potential), or a "
        "pendulum's phase portrait (phase). Default: energy for several files, else orbit "
        "for the Kepler systems and phase for the pendulums. Needs matplotlib.",
        "  keplerfast plot leapfrog.npz yoshida4.npz --kind energy -o energy.png",
    )
    p.add_argument("files", nargs="+", type=Path, metavar="FILE.npz", help="output of keplerfast run")
    p.add_argument("--kind", choices=PLOT_KINDS, help="what to draw")
    p.add_argument("--orbit", type=_whole, default=0, metavar="INDEX", help="which orbit of a batch (flat index, default 0)")
    p.add_argument("--dpi", type=_whole, default=120, help="resolution (default 120)")
    p.add_argument("-o", "--output", type=Path, required=True, metavar="OUT.png", help="the picture file")
    p.set_defaults(handler=_cmd_plot)


def _cmd_plot(args: argparse.Namespace) -> int:
    from . import plot

    _writable(args.output, "plot: -o")
    trajs = [read_output(f)[0] for f in args.files]
    kind = args.kind or _default_kind(trajs)
    if kind != "energy" and len(trajs) > 1:
        raise UsageError(f"plot: --kind {kind} draws one file, got {len(trajs)}")
    if kind == "energy":
        fig = plot.energy_error(trajs)
    else:
        draw = {"orbit": plot.orbit, "potential": plot.effective_potential, "phase": plot.phase_portrait}[kind]
        fig = draw(trajs[0], index=args.orbit)
    fig.savefig(args.output, dpi=args.dpi)
    print(f"wrote {args.output}")
    return 0


def _default_kind(trajs: Sequence[Trajectory]) -> str:
    from .systems import SimplePendulum, SphericalPendulum

    if len(trajs) > 1:
        return "energy"
    return "phase" if isinstance(trajs[0].system, (SimplePendulum, SphericalPendulum)) else "orbit"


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


def main(argv: Sequence[str] | None = None) -> int:
    """The console script `keplerfast`; returns the exit status."""
    args_list = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    try:
        # Unknown arguments are the harness's for `bench` and a mistake for the rest.
        args, extra = parser.parse_known_args(args_list)
        if args.command == "bench":
            args.passthrough = extra
        elif extra:
            raise UsageError(f"{args.command}: unrecognized arguments: {' '.join(extra)}")
        return int(args.handler(args))
    except (UsageError, ValueError, OSError, ImportError) as exc:
        # UsageError: the command line; ValueError/CheckpointError: the library's input
        # checks; OSError: files; ImportError: a missing optional extra.
        message = " ".join(str(exc).split())
        print(f"{PROG}: error: {message}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
