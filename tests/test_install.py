"""The package installs from its wheel and runs outside the repository.

The wheel is built from a copy of the sources (the checkout gains no build folders), installed
without its dependencies into a fresh virtualenv that borrows this environment's installed
packages (torch and the rest are not downloaded again), and run from another folder: the
shipped presets are package data, found by name.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("workbench", "tasks", "costs", "rl", "deploy", "presets")


def _run(command: list[str | Path], cwd: Path, timeout_s: float) -> str:
    env = {key: value for key, value in os.environ.items() if key not in ("PYTHONPATH", "PYTHONHOME")}
    done = subprocess.run(
        [str(part) for part in command], cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout_s
    )
    assert done.returncode == 0, f"{command} exited {done.returncode}:\n{done.stdout[-2000:]}\n{done.stderr[-4000:]}"
    return done.stdout


@pytest.mark.slow
def test_the_wheel_installed_elsewhere_plans_with_a_shipped_preset_named_from_another_folder(tmp_path: Path) -> None:
    source = tmp_path / "source"
    ignore = shutil.ignore_patterns("__pycache__", "*.egg-info")
    for name in PACKAGES:
        shutil.copytree(ROOT / name, source / name, ignore=ignore)
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(ROOT / name, source / name)
    wheels = tmp_path / "wheels"
    _run(
        [sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation", "-w", wheels, source],
        tmp_path,
        120,
    )
    (wheel,) = wheels.glob("smpc2rl-*.whl")
    with zipfile.ZipFile(wheel) as archive:
        shipped = {name for name in archive.namelist() if name.startswith("presets/")}
    assert {f"presets/{path.name}" for path in (ROOT / "presets").glob("*.json")} <= shipped

    venv = tmp_path / "venv"
    _run([sys.executable, "-m", "venv", "--without-pip", venv], tmp_path, 60)
    python = venv / "bin" / "python"
    site = Path(_run([python, "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"], tmp_path, 30).strip())
    # This environment's packages after the venv's own; its .pth files (the editable install of
    # the checkout among them) are not processed from there, so the wheel's copy is imported.
    (site / "borrowed.pth").write_text(sysconfig.get_path("purelib") + "\n")
    _run(
        [sys.executable, "-m", "pip", "--python", python, "install", "-q", "--no-deps", "--no-index", wheel],
        tmp_path,
        60,
    )

    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    where = _run(
        [python, "-c", "import presets, workbench; print(workbench.__file__, presets.__file__)"], elsewhere, 60
    )
    assert all(Path(path).is_relative_to(site) for path in where.split()), where
    summary = _run(
        [venv / "bin" / "smpc2rl", "plan", "--preset", "toy_push_cpu", "--episodes", "2", "--samples-per-tile", "16"],
        elsewhere,
        120,
    )
    assert '"episodes": 2' in summary, summary
