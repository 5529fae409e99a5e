"""The toy preset's two long runs, as a user starts them, in processes of their own.

`smpc2rl run-preset toy_push_cpu --budget small` (SMPC teacher episodes, expert
collection, TD3 with the expert data, evaluation, ONNX export, sim-to-sim, the report)
and the same preset's TD3 without the expert data for the learning test's budget. They
take most of the suite's time, so a session that needs them starts both as soon as
collection is done (tests/conftest.py) and they run beside the other tests; a test that
reads one waits for it.
"""

from __future__ import annotations

import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

TOY_PRESET = Path(__file__).resolve().parents[1] / "presets" / "toy_push_cpu.json"
NO_EXPERT_STEPS = 3000  # the learning test's budget, with and without the expert data
TIMEOUT_S = 2400


@dataclass(frozen=True)
class Finished:
    out: Path
    result: subprocess.CompletedProcess


class Background:
    """A CLI command running in its own process, its output kept in files."""

    def __init__(self, out: Path, arguments: list[str]) -> None:
        out.parent.mkdir(parents=True, exist_ok=True)
        self.out = out
        self.arguments = [sys.executable, "-m", "workbench.cli", *arguments]
        self._stdout = (out.parent / f"{out.name}.stdout").open("w+")
        self._stderr = (out.parent / f"{out.name}.stderr").open("w+")
        self.process = subprocess.Popen(self.arguments, stdout=self._stdout, stderr=self._stderr, text=True)

    def wait(self) -> Finished:
        returncode = self.process.wait(timeout=TIMEOUT_S)
        self._stdout.seek(0)
        self._stderr.seek(0)
        result = subprocess.CompletedProcess(self.arguments, returncode, self._stdout.read(), self._stderr.read())
        return Finished(self.out, result)

    def stop(self) -> None:
        if self.process.poll() is None:
            self.process.kill()
            self.process.wait()
        self._stdout.close()
        self._stderr.close()


def run_preset(out: Path, *extra: str) -> subprocess.CompletedProcess:
    """`smpc2rl run-preset` on the toy preset with the small budget, waited for."""
    command = [sys.executable, "-m", "workbench.cli", "run-preset", str(TOY_PRESET), "--budget", "small"]
    return subprocess.run([*command, "--out", str(out), *extra], capture_output=True, text=True, timeout=TIMEOUT_S)


def start_preset_run(out: Path) -> Background:
    return Background(out, ["run-preset", str(TOY_PRESET), "--budget", "small", "--out", str(out)])


def start_no_expert_training(out: Path) -> Background:
    return Background(
        out, ["train", "--preset", str(TOY_PRESET), "--no-expert", "--steps", str(NO_EXPERT_STEPS), "--out", str(out)]
    )
