"""Bad input stops at the boundary: the settings models reject non-finite numbers, booleans
for numbers and sizes past what memory or time allow, and every CLI error names the file
and the field, with no traceback, whatever the preset path holds."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest
import torch

from costs.registry import cost_model
from rl.buffer import ReplayBuffer
from rl.config import TD3Config
from tasks import memory
from tasks.env import Env
from tasks.files import MAX_DOCUMENT_BYTES
from tasks.memory import InsufficientMemory
from tasks.registry import make_task
from workbench.cli.main import main
from workbench.planning.smpc import SMPC, PlannerConfig
from workbench.presets import InvalidPreset, load_preset

SHIPPED = Path(__file__).resolve().parents[3] / "presets" / "toy_push_cpu.json"


def _preset(tmp_path: Path, edit, name: str = "edited.json") -> Path:
    data = json.loads(SHIPPED.read_text())
    edit(data)
    path = tmp_path / name
    path.write_text(json.dumps(data))  # json writes NaN and Infinity as the bare words
    return path


def _error(path: Path) -> str:
    with pytest.raises(InvalidPreset) as caught:
        load_preset(path)
    return str(caught.value)


@pytest.mark.parametrize("value", [float("nan"), float("inf"), float("-inf")])
def test_non_finite_randomization_range_is_rejected_naming_the_field(tmp_path: Path, value: float) -> None:
    path = _preset(tmp_path, lambda p: p["task_config"].update(randomization={"mass_scale": {"low": value, "high": 1}}))
    message = _error(path)
    assert str(path) in message and "task_config.randomization.mass_scale.low" in message and "finite" in message


def test_nan_weight_is_reported_as_not_finite_not_as_out_of_bounds(tmp_path: Path) -> None:
    message = _error(_preset(tmp_path, lambda p: p["weights"].update(puck_to_goal=float("nan"))))
    assert "weights.puck_to_goal" in message and "finite" in message and "less than" not in message


def test_unknown_weight_name_lists_the_valid_ones(tmp_path: Path) -> None:
    message = _error(_preset(tmp_path, lambda p: p["weights"].update(puck_to_gaol=1.0)))
    assert "puck_to_gaol" in message and "puck_to_goal, pusher_behind_puck, effort" in message


@pytest.mark.parametrize(
    ("section", "field"),
    [("planner", "samples_per_tile"), ("training", "policy_delay"), ("weights", "effort"), ("task_config", "gamma")],
)
def test_a_boolean_is_not_a_number(tmp_path: Path, section: str, field: str) -> None:
    message = _error(_preset(tmp_path, lambda p: p[section].update({field: True})))
    assert section in message and field in message and "must be a number, not true" in message


@pytest.mark.parametrize(
    ("field", "value"),
    [("policy_delay", 1e9), ("buffer_size", 1e13), ("batch_size", 1e12), ("actor_hidden", [0, -5]),
     ("critic_hidden", []), ("learning_starts", 1e15), ("tau", float("nan"))],
)  # fmt: skip
def test_training_settings_have_sane_bounds(tmp_path: Path, field: str, value: object) -> None:
    message = _error(_preset(tmp_path, lambda p: p["training"].update({field: value})))
    assert f"training.{field}" in message


def test_networks_need_at_least_one_unit_per_layer() -> None:
    with pytest.raises(ValueError, match="greater than or equal to 1"):
        TD3Config(actor_hidden=(0, -5))
    assert TD3Config(actor_hidden=[64, 64]).actor_hidden == (64, 64)  # lists from JSON still read


def test_a_replan_too_long_to_be_control_is_rejected() -> None:
    with pytest.raises(ValueError, match=r"K x T = 65536 x 1000 = 65,536,000\) must be <= 4,194,304"):
        PlannerConfig(samples_per_tile=65536, horizon_steps=1000)


def test_planner_buffers_that_do_not_fit_are_refused_before_allocating(monkeypatch: pytest.MonkeyPatch) -> None:
    env = Env(make_task("toy_push"), "mujoco", nworld=8, seed=0)
    monkeypatch.setattr(memory, "free_bytes", lambda device: 1000)
    with pytest.raises(InsufficientMemory, match=r"M x K x T = 1 x 8 x 50"):
        SMPC(PlannerConfig(samples_per_tile=8), env, cost_model("toy_push"))


def test_a_replay_buffer_larger_than_memory_is_refused_before_allocating() -> None:
    with pytest.raises(InsufficientMemory, match="buffer_size=2,147,483,648 transitions"):
        ReplayBuffer(2**31, {"actor_obs": 64, "reward": 0}, torch.device("cpu"))


def _bad_paths(tmp_path: Path) -> dict[str, tuple[Path, str]]:
    folder = tmp_path / "folder.json"
    folder.mkdir()
    binary = tmp_path / "binary.json"
    binary.write_bytes(b'{"name": "\xff\xfe"}')
    pipe = tmp_path / "pipe.json"
    os.mkfifo(pipe)  # an ordinary open waits for a writer forever
    huge = tmp_path / "huge.json"
    with open(huge, "wb") as stream:
        stream.truncate(MAX_DOCUMENT_BYTES + 1)  # sparse: no disk is used
    paths = {
        "directory": (folder, "is a directory"),
        "non-UTF-8": (binary, "is not UTF-8"),
        "device": (Path("/dev/zero"), "is a character device, not a regular file"),  # endless
        "named pipe": (pipe, "is a named pipe, not a regular file"),
        "oversized": (huge, "is larger than the 64 MiB a document may be"),
    }
    if os.geteuid() != 0:  # root reads anything
        locked = tmp_path / "locked.json"
        locked.write_text(SHIPPED.read_text())
        locked.chmod(0)
        paths["unreadable"] = (locked, "cannot be read")
    return paths


@pytest.mark.parametrize(
    "command",
    [["plan", "--episodes", "1", "--preset"], ["collect", "--dataset-samples", "1", "--preset"],
     ["train", "--steps", "1", "--preset"], ["run-preset"]],
)  # fmt: skip
def test_unreadable_preset_paths_are_clear_errors_in_every_command(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], command: list[str]
) -> None:
    for kind, (path, reason) in _bad_paths(tmp_path).items():
        assert main([*command, str(path)]) == 2, kind
        err = capsys.readouterr().err
        assert str(path) in err and reason in err and "Traceback" not in err, (kind, err)


def test_cli_names_the_file_and_field_of_a_nan_weight(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = _preset(tmp_path, lambda p: p["weights"].update(effort=float("nan")))
    assert main(["plan", "--episodes", "1", "--preset", str(path)]) == 2
    err = capsys.readouterr().err
    assert str(path) in err and "weights.effort" in err and "finite" in err


def test_cli_refuses_a_planner_override_past_its_bound(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["plan", "--task", "toy_push", "--samples-per-tile", "65536", "--horizon-steps", "1000"]) == 2
    err = capsys.readouterr().err
    assert "planner.samples_per_tile x planner.horizon_steps" in err and "Traceback" not in err
