"""Where an artefact came from: the code's commit and the exact physics and learning
libraries, recorded in every dataset, checkpoint and exported policy.

MuJoCo Warp's users report results that change between releases and between the CPU and
the GPU engine; a dataset collected on one physics version and trained on another is a
quiet source of such differences. So every artefact carries `provenance()`, and
`physics_changes` says which of the physics libraries differ from the running ones
(`smpc2rl train` warns with it).
"""

from __future__ import annotations

import os
import subprocess
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

PHYSICS = ("mujoco", "mujoco-warp", "warp-lang")
LIBRARIES = (*PHYSICS, "torch", "numpy")


CODE_VERSION_VARIABLE = "SMPC2RL_CODE_VERSION"


def code_version() -> str:
    """`git describe` of the checkout this code runs from ("-dirty" with local edits). A
    tree shipped without its `.git` (a `git archive` copied to a cluster or a cloud GPU)
    names its commit in `SMPC2RL_CODE_VERSION`, so its artefacts are not "unknown"; a
    checkout's own git wins over a stale variable."""
    here = Path(__file__).resolve().parent
    try:
        described = subprocess.run(
            ["git", "-C", str(here), "describe", "--always", "--dirty"], capture_output=True, text=True, check=True
        )
        return described.stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return os.environ.get(CODE_VERSION_VARIABLE) or "unknown"


def library_versions() -> dict[str, str | None]:
    """Installed versions of the physics and learning libraries (None: not installed)."""
    found: dict[str, str | None] = {}
    for name in LIBRARIES:
        try:
            found[name] = version(name)
        except PackageNotFoundError:
            found[name] = None
    return found


def provenance() -> dict[str, object]:
    return {"code_version": code_version(), "libraries": library_versions()}


def physics_changes(recorded: dict[str, str | None]) -> list[str]:
    """'mujoco 3.3.0 -> 3.3.1' for each physics library whose recorded version is not the
    running one; nothing for artefacts that recorded none."""
    running = library_versions()
    return [
        f"{name} {recorded[name]} -> {running[name]}"
        for name in PHYSICS
        if name in recorded and recorded[name] != running[name]
    ]
