"""The release workflow builds what a user without Rust needs: an abi3 wheel for each
common platform (manylinux and musllinux on x86-64 and aarch64, macOS on both, Windows)
and an sdist, and publishes only from a tag after every build succeeded."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

WORKFLOW = Path(__file__).resolve().parent.parent / ".github" / "workflows" / "release.yml"


def load() -> dict[Any, Any]:
    data = yaml.safe_load(WORKFLOW.read_text(encoding="utf-8"))
    assert isinstance(data, dict)
    return data


def maturin_steps(job: dict[str, Any]) -> list[dict[str, Any]]:
    return [s for s in job["steps"] if str(s.get("uses", "")).startswith("PyO3/maturin-action@")]


def targets(job: dict[str, Any]) -> set[str]:
    return {p["target"] for p in job["strategy"]["matrix"]["platform"]}


def test_wheels_for_every_common_platform() -> None:
    jobs = load()["jobs"]
    assert targets(jobs["linux"]) == {"x86_64", "aarch64"}
    assert targets(jobs["musllinux"]) == {"x86_64", "aarch64"}
    assert targets(jobs["macos"]) == {"x86_64", "aarch64"}
    assert "x64" in targets(jobs["windows"])
    assert maturin_steps(jobs["musllinux"])[0]["with"]["manylinux"].startswith("musllinux")
    assert maturin_steps(jobs["linux"])[0]["with"]["manylinux"] == "auto"
    for name in ("linux", "musllinux", "macos", "windows"):
        (build,) = maturin_steps(jobs[name])
        assert "--release" in build["with"]["args"].split(), name


def test_sdist_and_a_release_gated_on_every_build() -> None:
    data = load()
    jobs = data["jobs"]
    assert maturin_steps(jobs["sdist"])[0]["with"]["command"] == "sdist"
    release = jobs["release"]
    assert set(release["needs"]) == {"linux", "musllinux", "macos", "windows", "sdist"}
    assert "refs/tags/" in release["if"]
    # PyYAML reads the bare key `on` as True.
    triggers = data.get("on", data.get(True))
    assert triggers["push"]["tags"]


def test_the_wheel_is_abi3_for_the_oldest_supported_python() -> None:
    """One wheel per platform serves every CPython from requires-python on."""
    import tomllib

    root = WORKFLOW.parent.parent.parent
    cargo = tomllib.loads((root / "Cargo.toml").read_text(encoding="utf-8"))
    project = tomllib.loads((root / "pyproject.toml").read_text(encoding="utf-8"))["project"]
    assert "abi3-py311" in cargo["dependencies"]["pyo3"]["features"]
    assert project["requires-python"] == ">=3.11"
    assert cargo["package"]["rust-version"]
    for job in load()["jobs"].values():
        for step in job["steps"]:
            if step.get("uses", "").startswith("actions/setup-python@"):
                assert step["with"]["python-version"] == "3.11"
