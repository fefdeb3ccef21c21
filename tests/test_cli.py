"""The `keplerfast` command, run as `python -m keplerfast` in subprocesses with small
step counts, its demo's logic, and `state_from_elements` (which `run --elements` uses)."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st

import keplerfast as kf
from keplerfast import _catalog, cli, demo, runfile

COMMANDS = ("demo", "run", "plot", "bench")


def keplerfast(*args: str | Path, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "keplerfast", *map(str, args)], capture_output=True, text=True, cwd=cwd, timeout=120
    )


def assert_usage_error(result: subprocess.CompletedProcess[str], *needles: str) -> None:
    assert result.returncode == 2, result
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("keplerfast: error: "), result.stderr
    assert "Traceback" not in result.stderr
    for needle in needles:
        assert needle in lines[0], lines[0]


# --- help --------------------------------------------------------------------------------


@pytest.mark.parametrize("command", COMMANDS)
def test_each_command_has_help_with_an_example(command: str) -> None:
    result = keplerfast(command, "--help")
    assert result.returncode == 0, result.stderr
    assert "example:" in result.stdout and f"keplerfast {command}" in result.stdout.split("example:")[1]


def test_top_level_help_lists_the_commands() -> None:
    result = keplerfast("--help")
    assert result.returncode == 0
    for command in COMMANDS:
        assert command in result.stdout


def test_run_help_lists_every_exported_system_and_its_parameters() -> None:
    text = keplerfast("run", "--help").stdout
    for name, cls in cli._systems().items():
        assert name in text
        for field in dataclasses.fields(cls):
            assert "--" + field.name.replace("_", "-") in text


@pytest.mark.parametrize("name", sorted(cli._systems()))
def test_each_systems_run_help_shows_its_state_layout_and_required_parameters(
    name: str, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as exited:
        cli.main(["run", name, "--help"])
    assert exited.value.code == 0
    text = " ".join(capsys.readouterr().out.split())
    cls = cli._systems()[name]
    layout = ",".join(cli.view(cls).state)
    assert len(cli.view(cls).state) == cls.dim and f"{cls.dim} values" in text and layout in text
    for field in dataclasses.fields(cls):
        flag = "--" + field.name.replace("_", "-")
        required = field.default is dataclasses.MISSING
        assert (f"{flag} X required" if required else f"{flag} X default") in text, flag
    # Only this system's parameters are offered.
    others = {f.name for c in cli._systems().values() for f in dataclasses.fields(c)} - {f.name for f in dataclasses.fields(cls)}
    assert not any(f" --{o.replace('_', '-')} X" in text for o in others)


@pytest.mark.parametrize("args", [("--state", "-1,0.5"), ("--state=-1,0.5",), ("--state", "-1e-1,5e-1")])
def test_negative_numbers_work_as_values(tmp_path: Path, args: tuple[str, ...]) -> None:
    out = tmp_path / "p.npz"
    assert cli.main(["run", "simple-pendulum", *args, "--dt", "-1e-3", "--steps", "10", "-o", str(out)]) == 0
    traj, _ = runfile.read(out)
    assert traj.dt == -1e-3 and traj.y[0, 0] in (-1.0, -0.1)


# --- demo --------------------------------------------------------------------------------


def test_demo_rows_rank_the_methods_as_theory_says() -> None:
    rows = {r.method: r for r in demo.run(steps=20_000, e=0.6)}
    assert list(rows) == list(demo.METHODS)
    for r in rows.values():
        assert r.steps == 20_000 and r.steps_per_second > 0
        assert np.isfinite([r.max_energy_error, r.max_angular_momentum_error, r.position_error]).all()
    energy = [rows[m].max_energy_error for m in ("leapfrog", "yoshida4", "yoshida6")]
    assert energy == sorted(energy, reverse=True)
    # Splittings of the Kepler problem conserve h to rounding; RK4 does not.
    assert max(rows[m].max_angular_momentum_error for m in ("leapfrog", "yoshida4", "yoshida8")) < 1e-13
    assert rows["rk4"].max_angular_momentum_error > 1e-12
    assert rows["yoshida8"].position_error < rows["yoshida4"].position_error < rows["leapfrog"].position_error


def test_demo_position_error_is_against_the_exact_orbit() -> None:
    (row,) = demo.run(steps=4_000, e=0.3, methods=["leapfrog"], steps_per_orbit=2_000)
    system, y0, period = demo.orbit(0.3)
    traj = kf.integrate(system, y0, period / 2_000, 4_000, "leapfrog")
    # Two whole periods: the exact solution is back at the start (to ~1e-14, far below
    # the leapfrog's phase error).
    assert row.position_error > 1e-8
    assert row.position_error == pytest.approx(np.linalg.norm(traj.final[:3] - y0[:3]), rel=1e-6)


@pytest.mark.parametrize(
    "kwargs, match",
    [({"e": 1.0}, "e:"), ({"steps": 0}, "steps"), ({"methods": ["euler"]}, "methods"), ({"methods": []}, "methods")],
)
def test_demo_rejects_bad_input(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        demo.run(**kwargs)


def test_demo_command_prints_the_table() -> None:
    result = keplerfast("demo", "--steps", "3000", "--e", "0.5", "--methods", "leapfrog,rk4")
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    assert "e = 0.5" in lines[0] and "3,000 steps" in lines[0]
    table = [line.split() for line in lines if line.startswith(("leapfrog", "rk4"))]
    assert [row[0] for row in table] == ["leapfrog", "rk4"]
    assert all(len(row) == 5 and all(np.isfinite(float(v)) for v in row[1:]) for row in table)


# --- run ---------------------------------------------------------------------------------


def load(path: Path) -> dict:
    with np.load(path, allow_pickle=False) as f:
        return {k: f[k] for k in f.files}


def test_run_kepler_from_elements_matches_the_library(tmp_path: Path) -> None:
    out = tmp_path / "orbit.npz"
    result = keplerfast("run", "kepler", "--gm", "2", "--elements", "1,0.6,0.3,0.2,0.1,0.5", "--method", "yoshida6",
                        "--dt", "1e-3", "--steps", "5e3", "--save-every", "70", "--monitor", "--no-progress", "-o", out)
    assert result.returncode == 0, result.stderr
    assert f"wrote {out}" in result.stdout
    got = load(out)
    y0 = kf.state_from_elements(2.0, 1.0, 0.6, 0.3, 0.2, 0.1, 0.5)
    want = kf.integrate(kf.Kepler(gm=2.0), y0, 1e-3, 5_000, "yoshida6", save_every=70, monitor=True)
    for name in ("t", "y", "final"):
        assert np.array_equal(got[name], getattr(want, name)), name
    assert str(got["status"]) == "ok"
    assert np.array_equal(got["energy_error"], want.energy_error())
    assert np.array_equal(got["angular_momentum_error"], want.angular_momentum_error())
    assert float(got["max_energy_error"]) == float(want.max_energy_error)
    meta = json.loads(str(got["metadata"]))
    assert meta["system"] == "kepler" and meta["parameters"]["gm"] == 2.0
    assert (meta["method"], meta["dt"], meta["steps"], meta["save_every"]) == ("yoshida6", 1e-3, 5_000, 70)
    assert meta["keplerfast"] == kf.__version__ and meta["interrupted"] is False


@pytest.mark.parametrize("suffix", [".csv", ".npy"])
def test_run_a_batch_from_a_file(tmp_path: Path, suffix: str) -> None:
    states = np.array([[1.0, 0.0], [2.5, 0.3], [0.1, -1.0]])
    source = tmp_path / f"states{suffix}"
    if suffix == ".csv":
        np.savetxt(source, states, delimiter=",")
    else:
        np.save(source, states)
    out = tmp_path / "p.npz"
    result = keplerfast("run", "simple-pendulum", "--length", "2", "--g", "9.8", "--input", source,
                        "--dt", "0.01", "--steps", "300", "--save-every", "30", "-o", out)
    assert result.returncode == 0, result.stderr
    got = load(out)
    want = kf.integrate(kf.SimplePendulum(length=2.0, g=9.8), np.loadtxt(source, delimiter=",") if suffix == ".csv" else states,
                        0.01, 300, save_every=30)
    assert got["y"].shape == (3, 11, 2)
    assert np.array_equal(got["y"], want.y) and got["status"].tolist() == ["ok"] * 3
    assert "angular_momentum_error" not in got  # the simple pendulum has none


def test_run_checkpoint_then_resume(tmp_path: Path) -> None:
    ckpt, first, again = tmp_path / "run.ckpt", tmp_path / "a.npz", tmp_path / "b.npz"
    common = ("--dt", "0.01", "--steps", "2000", "--save-every", "100")
    assert keplerfast("run", "two-body", "--m1", "1", "--m2", "0.5", "--state", "1,0,0,0,0,0,0,1,0,0,0,0",
                      *common, "--checkpoint", ckpt, "--checkpoint-every", "500", "-o", first).returncode == 0
    result = keplerfast("run", "--resume", ckpt, "-o", again)
    assert result.returncode == 0, result.stderr
    a, b = load(first), load(again)
    for name in ("t", "y", "final", "energy_error"):
        assert np.array_equal(a[name], b[name]), name
    meta = json.loads(str(b["metadata"]))
    assert meta["system"] == "two-body" and meta["parameters"] == _catalog.parameters(kf.TwoBody(m1=1.0, m2=0.5))
    assert meta["resumed_from"] == str(ckpt) and meta["save_every"] == 100


def test_cli_output_reads_back_as_a_trajectory(tmp_path: Path) -> None:
    out = tmp_path / "k.npz"
    keplerfast("run", "kepler", "--state", "1,0,0,0,1.1,0", "--dt", "0.01", "--steps", "100", "--monitor", "-o", out)
    traj, meta = runfile.read(out)
    want = kf.integrate(kf.Kepler(), [1, 0, 0, 0, 1.1, 0], 0.01, 100, monitor=True)
    assert traj.system == want.system and traj.status == "ok" and traj.steps == 100
    assert np.array_equal(traj.y, want.y) and traj.max_energy_error == want.max_energy_error
    assert meta["steps"] == 100


@pytest.mark.parametrize(
    "args, needles",
    [
        (("frobnicate",), ("invalid choice",)),
        (("run", "kepler", "--state", "1,0,0,0,1,0", "--dt", "0.1", "--steps", "10"), ("-o",)),
        (("run", "kepler", "--length", "2", "--state", "1,0,0,0,1,0", "--dt", "0.1", "--steps", "10", "-o", "x.npz"),
         ("--length does not apply to kepler",)),
        (("run", "two-body", "--state", "0,0,0,0,0,0,0,0,0,0,0,0", "--dt", "0.1", "--steps", "1", "-o", "x.npz"),
         ("--m1 and --m2 are required",)),
        (("run", "kepler", "--state", "1,0,0", "--dt", "0.1", "--steps", "10", "-o", "x.npz"),
         ("--state takes 6", "x,y,z,vx,vy,vz", "got 3")),
        (("run", "kepler", "--state", "1,0,x", "--dt", "0.1", "--steps", "10", "-o", "x.npz"), ("--state",)),
        (("run", "kepler", "--state", "1,0,0,0,1,0", "--dt", "0", "--steps", "10", "-o", "x.npz"), ("--dt:", "non-zero")),
        (("run", "kepler", "--state", "1,0,0,0,1,0", "--dt", "0.1", "--steps", "1.5", "-o", "x.npz"), ("--steps",)),
        (("run", "kepler", "--state", "1,0,0,0,1,0", "--dt", "0.1", "--steps", "10", "--method", "euler", "-o", "x.npz"),
         ("--method euler", "yoshida4")),
        (("run", "kepler", "--gm", "-1", "--state", "1,0,0,0,1,0", "--dt", "0.1", "--steps", "1", "-o", "x.npz"),
         ("--gm -1", "positive")),
        (("run", "kepler", "--state", "1,0,0,0,1,0", "--dt", "0.1", "--steps", "-5", "-o", "x.npz"), ("--steps:", ">= 0")),
        (("run", "kepler", "--state", "1,0,0,0,nan,0", "--dt", "0.1", "--steps", "1", "-o", "x.npz"), ("--state:", "finite")),
        (("run", "kepler", "--state", "1,0,0,0,1,0", "--dt", "0.1", "--steps", "1", "--save-every", "0", "-o", "x.npz"),
         ("--save-every:",)),
        (("run", "kepler", "--state", "1,0,0,0,1,0", "--dt", "1e-3", "--steps", "1e12", "--save-every", "1", "-o", "x.npz"),
         ("max_output_bytes", ".zarr")),
        (("run", "kepler", "--input", "nofile.npy", "--dt", "0.1", "--steps", "1", "-o", "x.npz"),
         ("--input nofile.npy: no such file",)),
        (("run", "simple-pendulum", "--elements", "1,0,0,0,0,0", "--dt", "0.1", "--steps", "1", "-o", "x.npz"),
         ("--elements is for kepler",)),
        (("run", "kepler", "--elements", "1,1.5,0,0,0,0", "--dt", "0.1", "--steps", "1", "-o", "x.npz"), ("a, e",)),
        (("run", "kepler", "--dt", "0.1", "--steps", "1", "-o", "x.npz"), ("initial conditions",)),
        (("run", "kepler", "--state", "1,0,0,0,1,0", "--dt", "0.1", "--steps", "1", "-o", "no/such/dir/x.npz"),
         ("does not exist",)),
        (("run", "kepler", "--state", "1,0,0,0,1,0", "--dt", "0.1", "--steps", "1", "--checkpoint", "c.ckpt", "-o", "x.npz"),
         ("--checkpoint-every:",)),
        (("run", "--resume", "missing.ckpt", "-o", "x.npz"), ("missing.ckpt",)),
        (("run", "--resume", "missing.ckpt", "--dt", "1", "-o", "x.npz"), ("drop --dt",)),
        (("run", "-o", "x.npz"), ("name a system",)),
        (("demo", "--e", "1.2"), ("--e:",)),
        (("plot", "missing.npz", "-o", "x.xyz"), ("-o x.xyz", ".png")),
        (("demo", "--bogus"), ("unrecognized arguments: --bogus",)),
        (("plot", "missing.npz", "-o", "x.png"), ("missing.npz: no such file",)),
    ],
)
def test_user_mistakes_are_one_line_with_exit_code_2(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str],
    args: tuple[str, ...], needles: tuple[str, ...],
) -> None:
    # In-process (the same `main` the console script calls) to spare interpreter starts;
    # the subprocess test below checks the real entry point.
    monkeypatch.chdir(tmp_path)
    code = cli.main(list(args))
    captured = capsys.readouterr()
    assert_usage_error(subprocess.CompletedProcess(args, code, captured.out, captured.err), *needles)
    assert not (tmp_path / "x.npz").exists()


@pytest.mark.parametrize(
    "args, needles",
    [
        (("run", "kepler", "--state", "1,0,0", "--dt", "0.1", "--steps", "10", "-o", "x.npz"), ("--state", "got 3")),
        (("demo", "--bogus"), ("unrecognized arguments: --bogus",)),
        (("frobnicate",), ("invalid choice",)),
    ],
)
def test_user_mistakes_from_the_real_entry_point(tmp_path: Path, args: tuple[str, ...], needles: tuple[str, ...]) -> None:
    assert_usage_error(keplerfast(*args, cwd=tmp_path), *needles)


INPUT_FILES = {
    "bool": np.ones((3, 6), dtype=bool),
    "complex": np.ones((3, 6), dtype=complex),
    "string": np.full((3, 6), "1.0"),
    "structured": np.zeros(3, dtype=[("x", float), ("y", float)]),
    "wrong-shape": np.ones((3, 4)),
    "empty": np.ones((0, 6)),
    "non-finite": np.array([[1.0, 0, 0, 0, np.inf, 0]]),
}


@pytest.mark.parametrize("kind", [*INPUT_FILES, "objects", "npz", "not-npy", "directory"])
def test_odd_input_files_are_one_line(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                      capsys: pytest.CaptureFixture[str], kind: str) -> None:
    monkeypatch.chdir(tmp_path)
    path = tmp_path / "states.npy"
    if kind in INPUT_FILES:
        np.save(path, INPUT_FILES[kind])
    elif kind == "objects":
        np.save(path, np.array([None] * 6, dtype=object), allow_pickle=True)
    elif kind == "npz":
        np.savez(path.with_suffix(".npz"), a=np.ones((3, 6)))
        path.with_suffix(".npz").rename(path)
    elif kind == "not-npy":
        path.write_text("1,0,0,0,1,0\n")
    else:
        path.mkdir()
    code = cli.main(["run", "kepler", "--input", str(path), "--dt", "0.1", "--steps", "1", "-o", "x.npz"])
    captured = capsys.readouterr()
    assert_usage_error(subprocess.CompletedProcess([], code, captured.out, captured.err), f"--input {path}:")
    assert not (tmp_path / "x.npz").exists()


def foreign_files(tmp_path: Path, good: Path) -> dict[str, Path]:
    """Files that `plot` must refuse in one line: each a damaged or foreign version of `good`."""
    arrays = dict(np.load(good))
    meta = json.loads(str(arrays["metadata"]))
    files: dict[str, Path] = {}

    def variant(name: str, **changes: object) -> None:
        path = tmp_path / f"{name}.npz"
        np.savez(path, **{k: v for k, v in {**arrays, **changes}.items() if v is not None})
        files[name] = path

    variant("no-metadata", metadata=None)
    variant("metadata-not-json", metadata=np.array("{not json"))
    variant("metadata-a-list", metadata=np.array("[1, 2]"))
    variant("other-format", metadata=np.array(json.dumps({**meta, "format": "other"})))
    variant("future-version", metadata=np.array(json.dumps({**meta, "format_version": 99})))
    variant("unknown-system", metadata=np.array(json.dumps({**meta, "system_class": "Pendulum3D"})))
    variant("bad-parameters", metadata=np.array(json.dumps({**meta, "parameters": {"gm": -1.0}})))
    variant("no-method", metadata=np.array(json.dumps({k: v for k, v in meta.items() if k != "method"})))
    variant("steps-a-string", metadata=np.array(json.dumps({**meta, "steps": "many"})))
    variant("no-y", y=None)
    variant("y-wrong-dim", y=arrays["y"][..., :4])
    variant("y-of-strings", y=arrays["y"].astype(str))
    variant("t-wrong-length", t=arrays["t"][:-1])
    variant("final-wrong-shape", final=arrays["final"][:3])
    variant("status-numbers", status=np.array(0))
    variant("no-stop-step", stop_step=None)
    (tmp_path / "picture.png").write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(100))
    files["a-png"] = tmp_path / "picture.png"
    np.save(tmp_path / "array.npy", np.zeros(3))
    files["a-npy"] = tmp_path / "array.npy"
    return files


def test_plot_validates_the_file_it_reads(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.chdir(tmp_path)
    good = tmp_path / "good.npz"
    assert cli.main(["run", "kepler", "--state", "1,0,0,0,1.1,0", "--dt", "0.01", "--steps", "50", "--save-every",
                     "5", "--monitor", "-o", str(good)]) == 0
    capsys.readouterr()
    for name, path in foreign_files(tmp_path, good).items():
        code = cli.main(["plot", str(path), "-o", "x.png"])
        captured = capsys.readouterr()
        assert_usage_error(subprocess.CompletedProcess([name], code, captured.out, captured.err), str(path))
        with pytest.raises(runfile.RunFileError):
            runfile.read(path)
    assert not (tmp_path / "x.png").exists()


def test_resume_of_a_damaged_checkpoint_is_a_usage_error(tmp_path: Path) -> None:
    (tmp_path / "bad.ckpt").write_bytes(b"KEPLERFAST-CHECKPOINT\n" + bytes(10))
    assert_usage_error(keplerfast("run", "--resume", "bad.ckpt", "-o", "x.npz", cwd=tmp_path), "truncated")


def test_plot_of_a_file_that_is_not_a_run_output(tmp_path: Path) -> None:
    np.savez(tmp_path / "other.npz", a=np.zeros(3))
    assert_usage_error(keplerfast("plot", "other.npz", "-o", "x.png", cwd=tmp_path), "not a keplerfast run file")


def test_plot_command_writes_a_png(tmp_path: Path) -> None:
    out = tmp_path / "k.npz"
    keplerfast("run", "kepler", "--elements", "1,0.5,0,0,0,0", "--dt", "0.01", "--steps", "700", "--save-every", "5", "-o", out)
    for kind in ("orbit", "potential", "energy"):
        png = tmp_path / f"{kind}.png"
        result = keplerfast("plot", out, "--kind", kind, "-o", png)
        assert result.returncode == 0, result.stderr
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert_usage_error(keplerfast("plot", out, "--kind", "phase", "-o", tmp_path / "p.png"),
                       "--kind phase is drawn for simple-pendulum and spherical-pendulum runs", "is a kepler run")
    assert_usage_error(keplerfast("plot", out, "--orbit", "5", "-o", tmp_path / "p.png"), "--orbit 5", "holds 1 orbit")
    assert_usage_error(keplerfast("plot", out, out, "--kind", "orbit", "-o", tmp_path / "p.png"), "one file")


# --- bench -------------------------------------------------------------------------------


def test_bench_passes_its_arguments_to_the_harness(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capfd: pytest.CaptureFixture[str]) -> None:
    script = tmp_path / "benches" / "run.py"
    script.parent.mkdir()
    script.write_text("import sys\nprint('harness got', sys.argv[1:])\nsys.exit(3)\n")
    monkeypatch.setattr(cli, "bench_script", lambda: script)
    assert cli.main(["bench", "--quick", "-n", "2", "kepler"]) == 3
    assert "harness got ['--quick', '-n', '2', 'kepler']" in capfd.readouterr().out
    assert cli.main(["bench", "--", "--help"]) == 3
    assert "harness got ['--help']" in capfd.readouterr().out


def test_bench_without_the_harness_is_a_clear_error(monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.setattr(cli, "bench_script", lambda: None)
    assert cli.main(["bench"]) == 2
    assert capsys.readouterr().err.startswith("keplerfast: error: bench: benches/run.py not found")


# --- state_from_elements -------------------------------------------------------------------

angles = st.floats(0.05, 2 * np.pi - 0.05)


@given(
    a=st.floats(0.1, 10.0),
    e=st.floats(0.01, 0.95),
    inclination=st.floats(0.05, np.pi - 0.05),
    raan=angles,
    arg_peri=angles,
    true_anomaly=angles,
    gm=st.floats(0.1, 10.0),
)
def test_elements_of_state_from_elements_round_trip(a: float, e: float, inclination: float, raan: float,
                                                    arg_peri: float, true_anomaly: float, gm: float) -> None:
    y = kf.state_from_elements(gm, a, e, inclination, raan, arg_peri, true_anomaly)
    el = kf.elements(gm, y)
    assert el.a == pytest.approx(a, rel=1e-9)
    assert el.e == pytest.approx(e, rel=1e-8, abs=1e-11)
    for got, want in ((el.inclination, inclination), (el.raan, raan), (el.arg_peri, arg_peri), (el.true_anomaly, true_anomaly)):
        assert np.angle(np.exp(1j * (got - want))) == pytest.approx(0.0, abs=1e-7)


@given(
    r=st.lists(st.floats(-3.0, 3.0), min_size=3, max_size=3),
    v=st.lists(st.floats(-1.5, 1.5), min_size=3, max_size=3),
)
def test_state_from_elements_of_a_state_round_trips(r: list[float], v: list[float]) -> None:
    y = np.array(r + v)
    assume(np.linalg.norm(y[:3]) > 0.1 and np.linalg.norm(np.cross(y[:3], y[3:])) > 0.05)
    el = kf.elements(1.0, y)
    # Away from the parabola and the degenerate (circular, equatorial) conventions.
    assume(abs(el.e - 1.0) > 1e-3 and el.e > 1e-6 and 1e-6 < el.inclination < np.pi - 1e-6)
    back = kf.state_from_elements(1.0, el.a, el.e, el.inclination, el.raan, el.arg_peri, el.true_anomaly)
    assert np.allclose(back, y, rtol=1e-7, atol=1e-9 * np.max(np.abs(y)))


def test_state_from_elements_is_vectorised_and_matches_the_perifocal_frame() -> None:
    a = np.array([[1.0], [2.0]])
    nu = np.array([0.0, np.pi / 2, np.pi])
    y = kf.state_from_elements(1.0, a, 0.5, 0.0, 0.0, 0.0, nu)
    assert y.shape == (2, 3, 6)
    # At pericentre of an equatorial orbit: r = a(1 - e) on x, v = sqrt(GM (1 + e) / (a (1 - e))) on y.
    assert np.allclose(y[:, 0], np.array([[0.5, 0, 0, 0, np.sqrt(3.0), 0], [1.0, 0, 0, 0, np.sqrt(1.5), 0]]))
    # A hyperbola (a < 0) inside its asymptotes.
    hyper = kf.state_from_elements(1.0, -1.0, 2.0, true_anomaly=1.0)
    assert kf.elements(1.0, hyper).e == pytest.approx(2.0)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"a": 1.0, "e": -0.1}, "e:"),
        ({"a": -1.0, "e": 0.5}, "a, e"),
        ({"a": 1.0, "e": 1.0}, "a, e"),
        ({"a": -1.0, "e": 2.0, "true_anomaly": 2.5}, "asymptotes"),
        ({"a": np.inf, "e": 0.1}, "a:"),
    ],
)
def test_state_from_elements_rejects_impossible_orbits(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        kf.state_from_elements(1.0, **kwargs)


def test_ctrl_c_writes_the_run_so_far_and_exits_130(tmp_path: Path) -> None:
    import signal
    import time

    out, ckpt = tmp_path / "k.npz", tmp_path / "k.ckpt"
    child = subprocess.Popen(
        [sys.executable, "-m", "keplerfast", "run", "kepler", "--elements", "1,0.6,0,0,0,0", "--method", "yoshida8",
         "--dt", "1e-3", "--steps", "2e8", "--save-every", "1e6", "--checkpoint", str(ckpt), "--checkpoint-every", "1e7",
         "-o", str(out)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    try:
        while not ckpt.exists():  # the run has begun
            assert child.poll() is None, child.communicate()
            time.sleep(0.01)
        time.sleep(0.2)
        child.send_signal(signal.SIGINT)
        stdout, stderr = child.communicate(timeout=120)
    finally:
        if child.poll() is None:
            child.kill()
    assert child.returncode == 130, stderr
    assert "interrupted at step" in stderr and "Traceback" not in stderr
    traj, meta = runfile.read(out)
    assert meta["interrupted"] is True and traj.interrupted
    assert 0 < traj.steps < 200_000_000 and traj.t[-1] == traj.steps * 1e-3
    assert np.array_equal(traj.y[-1], traj.final)


# --- any command line: an answer or one line, never a traceback ----------------------------

VOCABULARY = [
    "run", "plot", "demo", "kepler", "two-body", "simple-pendulum", "spherical-pendulum", "radial-kepler",
    "--state", "--elements", "--input", "--dt", "--steps", "--save-every", "--method", "--gm", "--m1", "--m2",
    "--length", "--g", "--c", "--threads", "--monitor", "--kind", "--orbit", "--checkpoint", "--checkpoint-every",
    "--resume", "-o", "--e", "--methods", "1", "0", "-1", "1e-2", "-1e-3", "nan", "inf", "1,0", "-1,0",
    "1,0,0,0,1,0", "1,0,0,0,1", "x", "", "7", "1e30", "leapfrog", "euler", "orbit", "energy", "phase",
    "potential", "out.npz", "out.zarr", "out.png", "states.npy", "flags.npy", "run.npz", "missing.npz", "run.ckpt",
]


@given(st.lists(st.sampled_from(VOCABULARY), min_size=1, max_size=12))
def test_any_command_line_is_answered_or_refused_in_one_line(tokens: list[str]) -> None:
    import contextlib
    import io
    import os
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        np.save(Path(tmp) / "states.npy", np.array([[1.0, 0, 0, 0, 1.0, 0]]))
        np.save(Path(tmp) / "flags.npy", np.ones((2, 6), dtype=bool))
        np.savez(Path(tmp) / "run.npz", y=np.zeros(3))
        (Path(tmp) / "run.ckpt").write_bytes(b"not a checkpoint")
        err, out = io.StringIO(), io.StringIO()
        cwd = os.getcwd()
        os.chdir(tmp)
        try:
            with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
                try:
                    code = cli.main(tokens)
                except SystemExit as exc:  # --help and --version exit through argparse
                    code = int(exc.code or 0)
        finally:
            os.chdir(cwd)
    lines = err.getvalue().strip().splitlines()
    assert code in (0, 2), (tokens, code, err.getvalue())
    if code == 2:
        assert len(lines) == 1 and lines[0].startswith("keplerfast: error: "), (tokens, err.getvalue())
    assert "Traceback" not in err.getvalue()
