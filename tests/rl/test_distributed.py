"""Data-parallel TD3 (rl.distributed) on CPU processes with gloo: the code path that runs
one learner per GPU under torchrun. Ranks must end with identical networks and
normalisers while stepping different environments, and only rank 0 logs."""

from __future__ import annotations

import json
import socket
import subprocess
import sys
from pathlib import Path

import torch
import torch.distributed as dist
import torch.multiprocessing as mp

from rl.config import TD3Config
from rl.dataset import load_replay
from rl.distributed import Group
from rl.trainer import Trainer
from tasks.registry import make_task
from workbench.presets import Preset, save_preset

SMALL = {
    "num_envs": 4, "batch_size": 32, "gradient_steps": 2, "buffer_size": 5_000, "actor_hidden": (16,),
    "critic_hidden": (16,), "eval_interval": 5, "eval_episodes": 2, "learning_starts": 2, "checkpoint_interval": 5,
    "checkpoint_buffer": False,
}  # fmt: skip


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def _learner(rank: int, world_size: int, port: int, expert: Path, out: Path) -> None:
    dist.init_process_group("gloo", init_method=f"tcp://127.0.0.1:{port}", rank=rank, world_size=world_size)
    torch.set_num_threads(1)
    group = Group(rank=rank, world_size=world_size)
    trainer = Trainer(
        make_task("toy_push"), TD3Config(**SMALL), out, expert=load_replay(expert), device="cpu", group=group
    )
    first_observation = trainer.actor_obs.clone()
    trainer.train(10, progress=False)
    agent = trainer.agent
    state = {
        "actor": torch.cat([p.flatten() for p in agent.actor.parameters()]),
        "critic": torch.cat([p.flatten() for p in agent.critic.parameters()]),
        "normalizer": torch.cat([agent.actor.normalizer.mean, agent.critic.normalizer.var]),
        "observation": first_observation.flatten(),
        "buffer": trainer.buffer.data["actor_obs"][: trainer.buffer.size].flatten(),
    }
    dist.barrier()  # rank 0's checkpoint at step 10 is written
    resumed = Trainer(
        make_task("toy_push"), TD3Config(**SMALL), out, expert=load_replay(expert), device="cpu", group=group
    )
    resumed.load(out / "checkpoint.pt")  # no buffer: each rank refills its shard, updates paced
    resumed.train(16, progress=False)
    state["resumed_updates"] = torch.tensor(resumed.agent.updates - agent.updates)
    torch.save(state, out.parent / f"rank{rank}.pt")
    dist.destroy_process_group()


def test_data_parallel_ranks_keep_identical_networks_on_different_environments(tmp_path: Path, expert: Path) -> None:
    mp.spawn(_learner, args=(2, _free_port(), expert, tmp_path / "run"), nprocs=2, join=True)
    zero, one = (torch.load(tmp_path / f"rank{r}.pt") for r in (0, 1))
    for key in ("actor", "critic", "normalizer"):
        torch.testing.assert_close(zero[key], one[key], rtol=0, atol=0)
    assert not torch.equal(zero["observation"], one["observation"])  # their own environments
    assert not torch.equal(zero["buffer"], one["buffer"])  # and their own buffer shards
    # The paced refill's update count agrees across ranks (else the gradient all-reduce
    # would hang), and is below the full rate: 2 a step over the 5 steps past learning_starts.
    assert int(zero["resumed_updates"]) == int(one["resumed_updates"])
    assert 0 < int(zero["resumed_updates"]) < 2 * 5
    lines = (tmp_path / "run" / "metrics.jsonl").read_text().splitlines()
    assert [json.loads(line)["env_steps"] for line in lines] == [5, 10, 15, 16]  # rank 0 alone logs
    assert json.loads(lines[1])["transitions"] == 10 * SMALL["num_envs"] * 2


def test_torchrun_starts_the_train_command_as_data_parallel_learners(tmp_path: Path, expert: Path) -> None:
    path = save_preset(Preset(name="toy_torchrun", task="toy_push", training=SMALL), tmp_path)
    run = tmp_path / "run"
    command = [
        sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc-per-node", "2",
        "-m", "workbench.cli", "train", "--preset", str(path), "--dataset", str(expert), "--steps", "10",
        "--out", str(run),
    ]  # fmt: skip
    result = subprocess.run(command, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr[-3000:]
    assert json.loads((run / "run.json").read_text())["learners"] == 2
    record = json.loads((run / "metrics.jsonl").read_text().splitlines()[-1])
    assert record["learners"] == 2 and record["transitions"] == 10 * SMALL["num_envs"] * 2
    assert (run / "checkpoint.pt").exists()
