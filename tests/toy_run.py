"""`smpc2rl run-preset toy_push_cpu --budget small` as a user runs it, in its own process."""

from __future__ import annotations

import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

TOY_PRESET = Path(__file__).resolve().parents[1] / "presets" / "toy_push_cpu.json"


@dataclass(frozen=True)
class PresetRun:
    out: Path
    result: subprocess.CompletedProcess


def run_preset(out: Path, *extra: str) -> subprocess.CompletedProcess:
    command = [sys.executable, "-m", "workbench.cli", "run-preset", str(TOY_PRESET), "--budget", "small"]
    return subprocess.run([*command, "--out", str(out), *extra], capture_output=True, text=True, timeout=1800)
