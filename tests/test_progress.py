"""The progress bar changes nothing but the terminal, and Ctrl-C returns the run so far,
marked interrupted, equal to a run of exactly that many steps."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import keplerfast as kf

Y0 = [0.4, 0.0, 0.0, 0.0, 2.0, 0.0]  # e = 0.6, a = 1, at pericentre


def test_progress_bar_changes_no_result(capsys: pytest.CaptureFixture[str]) -> None:
    kwargs = dict(dt=1e-3, steps=30_001, method="yoshida6", save_every=1_000, monitor=True)
    quiet = kf.integrate(kf.Kepler(), Y0, **kwargs)
    capsys.readouterr()
    shown = kf.integrate(kf.Kepler(), Y0, progress=True, **kwargs)
    bar = capsys.readouterr().err
    assert "30.0k/30.0k" in bar and "step" in bar
    for name in ("t", "y", "final", "max_energy_error"):
        assert np.array_equal(getattr(shown, name), getattr(quiet, name)), name
    assert not shown.interrupted


def test_progress_without_tqdm_says_what_to_install(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "tqdm", None)
    monkeypatch.setitem(sys.modules, "tqdm.auto", None)
    with pytest.raises(ImportError, match=r"keplerfast\[progress\]"):
        kf.integrate(kf.Kepler(), Y0, 1e-3, 10, progress=True)


CHILD = """
import json, sys, keplerfast as kf
print("started", flush=True)
traj = kf.integrate(kf.Kepler(), {y0}, 1e-3, {steps}, "yoshida8", save_every={save_every}, progress=False,
                    checkpoint={checkpoint!r}, checkpoint_every={every})
print(json.dumps({{
    "interrupted": traj.interrupted,
    "steps": traj.steps,
    "t_last": traj.t[-1].hex(),
    "final": [v.hex() for v in traj.final],
    "last_saved": [v.hex() for v in traj.y[-1]],
    "status": traj.status,
}}), flush=True)
"""


def test_ctrl_c_returns_the_run_so_far(tmp_path: Path) -> None:
    # Long enough that SIGINT lands mid-run (the engine is called about 100 times, so
    # it answers within about 1% of the run).
    steps, save_every, every = 200_000_000, 1_000_000, 7_000_000
    code = CHILD.format(y0=Y0, steps=steps, save_every=save_every, checkpoint=str(tmp_path / "c.ckpt"), every=every)
    child = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert child.stdout is not None
        assert child.stdout.readline().strip() == "started"
        while not (tmp_path / "c.ckpt").exists():  # integrate has begun
            assert child.poll() is None, child.communicate()
            time.sleep(0.01)
        time.sleep(0.2)  # into the engine's first call
        child.send_signal(signal.SIGINT)
        out, err = child.communicate(timeout=120)
    finally:
        if child.poll() is None:
            child.kill()
    assert child.returncode == 0, err
    result = json.loads(out)
    assert result["interrupted"] is True
    done = result["steps"]
    assert 0 < done < steps
    assert float.fromhex(result["t_last"]) == done * 1e-3
    # The run so far is exactly a run of `done` steps, and its last row is its final state.
    exact = kf.integrate(kf.Kepler(), Y0, 1e-3, done, "yoshida8", save_every=save_every)
    assert [float.fromhex(v) for v in result["final"]] == exact.final.tolist()
    assert [float.fromhex(v) for v in result["last_saved"]] == exact.y[-1].tolist()
    assert result["status"] == "ok"
    # Ctrl-C also checkpointed that point: resuming finishes the whole run.
    from keplerfast import checkpoint

    assert checkpoint.read_file(tmp_path / "c.ckpt")[0]["simulation"]["steps_done"] == done
