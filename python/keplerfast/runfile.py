"""The `.npz` run file that `keplerfast run` writes and `keplerfast plot` reads.

One numpy `.npz` (no pickles) holding arrays and a JSON description, version 1:

| entry | shape | what |
|---|---|---|
| `t` | `(n_saved,)`, or `(..., n_saved)` for a time-transformed method | times of the saved states |
| `y` | `(..., n_saved, dim)` | the saved states |
| `final` | `(..., dim)` | the final states |
| `status` | `()` or `(...)`, str | "ok" or why the orbit stopped |
| `stop_step` | as `status`, int | steps each orbit completed |
| `energy_error` | `(..., n_saved)` | (E − E0)/\\|E0\\| |
| `angular_momentum_error` | `(..., n_saved)` | where the system has one |
| `max_energy_error`, `max_angular_momentum_error` | as `status` | with `--monitor` |
| `events_orbit`, `events_event`, `events_t`, `events_y` | `(k,)`, `(k,)`, `(k,)`, `(k, dim)` | with `--event`: each event's orbit (flat index), kind (index into the metadata's `events`), time and state |
| `metadata` | `()`, str | JSON: `format` = "keplerfast-run", `format_version`, `system`, `system_class`, `parameters`, `method`, `dt`, `steps`, `batch_shape`, `interrupted`, and how the run was made |

Arrays load with `numpy.load`; the metadata with `json.loads(str(f["metadata"]))`.
`read(path)` checks all of it and gives back the `Trajectory`.
"""

from __future__ import annotations

import json
import os
import zipfile
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np

from . import _catalog
from .checkpoint import atomic_file
from .simulation import Trajectory

FORMAT = "keplerfast-run"
VERSION = 1


class RunFileError(ValueError):
    """A file that is not a keplerfast run file, or one whose contents do not agree."""


def metadata(traj: Trajectory, **settings: Any) -> dict[str, Any]:
    """The description of a run stored beside its arrays (`settings`: how it was made)."""
    import keplerfast as kf

    record = _catalog.to_record(traj.system)
    return {
        "format": FORMAT,
        "format_version": VERSION,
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


def write(path: str | os.PathLike[str], traj: Trajectory, meta: dict[str, Any]) -> None:
    """Writes a run's arrays and `meta` (from `metadata`) to one .npz, atomically."""
    arrays: dict[str, Any] = {
        "t": traj.t,
        "y": traj.y,
        "final": traj.final,
        "status": np.asarray(traj.status),
        "stop_step": np.asarray(traj.stop_step),
        "energy_error": traj.energy_error(),
        "metadata": np.array(json.dumps(meta)),
    }
    if traj.system.conserved_momentum(traj.y[..., :1, :]) is not None:
        arrays["angular_momentum_error"] = traj.angular_momentum_error()
    if traj.max_energy_error is not None:
        arrays["max_energy_error"] = np.asarray(traj.max_energy_error)
        arrays["max_angular_momentum_error"] = np.asarray(traj.max_angular_momentum_error)
    if traj.events is not None and traj.events.kinds:
        ev = traj.events
        arrays.update(events_orbit=ev.orbit, events_event=ev.event, events_t=ev.t, events_y=ev.y)
        arrays["metadata"] = np.array(json.dumps({**meta, "events": [e.record() for e in ev.kinds]}))
    with atomic_file(Path(path)) as f:
        np.savez(f, **arrays)


def _load(path: Path) -> dict[str, np.ndarray]:
    if not path.exists():
        raise RunFileError(f"{path}: no such file")
    if path.is_dir():
        raise RunFileError(f"{path}: is a directory, not a run file (.npz)")
    try:
        loaded = np.load(path, allow_pickle=False)
        if not isinstance(loaded, np.lib.npyio.NpzFile):
            raise RunFileError(f"{path}: a single .npy array, not a keplerfast run file (.npz)")
        with loaded as f:
            return {k: f[k] for k in f.files}
    except RunFileError:
        raise
    except (ValueError, OSError, EOFError, zipfile.BadZipFile):
        # numpy's own words (e.g. its advice on allow_pickle) would only confuse here.
        raise RunFileError(f"{path}: not a keplerfast run file (expected the .npz that keplerfast run writes)") from None


def _require(path: Path, meta: dict[str, Any], key: str, *kinds: type) -> Any:
    value = meta.get(key)
    # JSON's true/false read as bool, which isinstance also counts as int.
    if not isinstance(value, kinds) or (isinstance(value, bool) and bool not in kinds):
        raise RunFileError(f"{path}: its metadata has no valid {key!r} (got {value!r})")
    return value


def _array(path: Path, arrays: dict[str, np.ndarray], name: str, shape: tuple[int, ...], kind: str) -> np.ndarray:
    a = arrays.get(name)
    if a is None:
        raise RunFileError(f"{path}: the run file has no {name!r} array")
    if a.dtype.kind not in kind or a.shape != shape:
        raise RunFileError(f"{path}: {name!r} is {a.dtype} of shape {a.shape}, expected shape {shape}")
    return a


def read(path: str | os.PathLike[str]) -> tuple[Trajectory, dict[str, Any]]:
    """The Trajectory and metadata of a run file, after checking that every entry is
    there, of the right kind and consistent; RunFileError (a ValueError) otherwise."""
    source = Path(path)
    arrays = _load(source)
    text = arrays.get("metadata")
    if text is None or text.dtype.kind != "U" or text.ndim != 0:
        raise RunFileError(f"{source}: not a keplerfast run file (no {FORMAT} metadata)")
    try:
        meta = json.loads(str(text))
    except ValueError:
        raise RunFileError(f"{source}: not a keplerfast run file (its metadata is not JSON)") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise RunFileError(f"{source}: not a keplerfast run file (no {FORMAT} metadata)")
    version = meta.get("format_version")
    if version != VERSION:
        raise RunFileError(f"{source}: run file format version {version!r}; this keplerfast reads version {VERSION}")
    try:
        system = _catalog.from_record({"class": meta.get("system_class"), "parameters": meta.get("parameters")})
    except (TypeError, ValueError) as exc:
        raise RunFileError(f"{source}: its system cannot be rebuilt ({exc})") from None
    method = _require(source, meta, "method", str)
    dt = float(_require(source, meta, "dt", int, float))
    steps = _require(source, meta, "steps", int)
    interrupted = _require(source, meta, "interrupted", bool)
    y = arrays.get("y")
    if y is None or y.dtype != np.float64 or y.ndim < 2 or y.shape[-1] != system.dim:
        got = "none" if y is None else f"{y.dtype} of shape {y.shape}"
        raise RunFileError(f"{source}: 'y' must be float64 states (..., n_saved, {system.dim}), got {got}")
    batch, n_saved = y.shape[:-2], y.shape[-2]
    t = arrays.get("t")
    if t is None or t.dtype != np.float64 or t.shape not in ((n_saved,), batch + (n_saved,)):
        raise RunFileError(f"{source}: 't' does not match 'y' {y.shape}")
    final = _array(source, arrays, "final", batch + (system.dim,), "f")
    status = _array(source, arrays, "status", batch, "U")
    stop_step = _array(source, arrays, "stop_step", batch, "iu")
    monitored = {}
    for name in ("max_energy_error", "max_angular_momentum_error"):
        monitored[name] = None if name not in arrays else _array(source, arrays, name, batch, "f")

    def scalar_or_array(a: np.ndarray | None, kind: type) -> Any:
        return None if a is None else (kind(a) if a.ndim == 0 else a)

    events = _events(source, arrays, meta, system, batch)

    traj = Trajectory(
        system=system,
        method=method,
        dt=dt,
        t=t,
        y=y,
        final=final,
        status=scalar_or_array(status, str),
        steps=steps,
        stop_step=scalar_or_array(stop_step, int),
        max_energy_error=scalar_or_array(monitored["max_energy_error"], float),
        max_angular_momentum_error=scalar_or_array(monitored["max_angular_momentum_error"], float),
        interrupted=interrupted,
        events=events,
    )
    return traj, meta


def _events(path: Path, arrays: dict[str, np.ndarray], meta: dict[str, Any], system: Any, batch: tuple[int, ...]) -> Any:
    """The run's `kf.Events` (None when it watched for none), checked."""
    from .events import Event, Events

    records = meta.get("events")
    if records is None:
        return None
    try:
        kinds = tuple(Event.from_record(r) for r in records)
    except (KeyError, TypeError, ValueError) as exc:
        raise RunFileError(f"{path}: its metadata's events are not valid ({exc})") from None
    t = arrays.get("events_t")
    k = 0 if t is None else t.shape[0]
    orbit = _array(path, arrays, "events_orbit", (k,), "iu")
    event = _array(path, arrays, "events_event", (k,), "iu")
    y = _array(path, arrays, "events_y", (k, system.dim), "f")
    _array(path, arrays, "events_t", (k,), "f")
    n = int(np.prod(batch, dtype=np.int64))
    if k and (orbit.min() < 0 or orbit.max() >= n or event.min() < 0 or event.max() >= len(kinds)):
        raise RunFileError(f"{path}: its events name orbits or kinds it does not have")
    return Events(orbit.astype(np.int64), event.astype(np.int64), t, y, kinds, batch, system)
