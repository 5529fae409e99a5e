"""A run's worlds and buffers are weighed before any is built: a world's cost is measured
on its own backend, and a run that would not fit is refused naming its settings, with the
estimate and the free memory, from the library and from `smpc2rl train`."""

from __future__ import annotations

from pathlib import Path

import pytest

from rl.config import TD3Config
from rl.footprint import measure_world
from rl.trainer import Trainer
from tasks import memory
from tasks.memory import InsufficientMemory
from tasks.registry import make_task
from workbench.cli.main import main

GIB = 2**30


def test_a_world_is_measured_on_its_backend_and_costs_at_least_its_state_row() -> None:
    task = make_task("toy_push")
    model = task.build_model()
    cost = measure_world(task, "mujoco", model, None)
    state_row = 8 * (model.nq + model.nv)  # qpos and qvel alone, in float64
    assert state_row < cost.bytes_per_world < 2**20 and cost.device.type == "cpu"
    assert cost.sizes["actor_obs"] > 0 and cost.sizes["action"] == 2


def test_measuring_leaves_torchs_generator_where_it_was() -> None:
    """Spot's probes build its walking network, whose layers draw their initial weights:
    a measured run must start from the weights an unmeasured one would."""
    import torch

    task = make_task("spot_reach")
    before = torch.random.get_rng_state()
    measure_world(task, "mujoco", task.build_model(), None)
    assert torch.equal(torch.random.get_rng_state(), before)


def test_a_million_worlds_that_do_not_fit_are_refused_before_any_is_built(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(memory, "free_bytes", lambda device: GIB)  # a machine with 1 GiB free
    with pytest.raises(InsufficientMemory) as caught:
        Trainer(make_task("toy_push"), TD3Config(num_envs=1_000_000), tmp_path / "run", device="cpu")
    message = str(caught.value)
    assert "more than the 1.0 GiB free there" in message and "on cpu" in message
    assert "num_envs=1,000,000 (+ 64 evaluation) worlds x" in message
    assert "buffer_size=16,777,216 transitions x" in message and "lower num_envs or buffer_size" in message


def test_train_refuses_a_run_that_does_not_fit_naming_the_field(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture
) -> None:
    monkeypatch.setattr(memory, "free_bytes", lambda device: GIB)
    command = ["train", "--preset", "toy_push_cpu", "--steps", "1", "--num-envs", "1000000", "--no-expert",
               "--out", str(tmp_path / "run")]  # fmt: skip
    assert main(command) == 2
    err = capsys.readouterr().err
    assert "num_envs=1,000,000" in err and "1.0 GiB free" in err and "Traceback" not in err
