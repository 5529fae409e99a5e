"""Collection by two worker processes into one dataset (the multi-GPU code path, on CPUs)."""

from __future__ import annotations

import json
import pickle
import subprocess
import sys
from pathlib import Path
from subprocess import PIPE

import numpy as np
import pytest
import torch

from rl.dataset import DatasetError, load_manifest, read_dataset
from tests.workbench.tabs import free_port
from workbench.collection import worker
from workbench.collection.collect import CollectSettings
from workbench.collection.parallel import WORKER_EPISODE_STRIDE, collect_parallel, gpu_devices
from workbench.collection.worker import WorkerJob
from workbench.planning.sim_spec import SimSpec
from workbench.presets import load_preset

PRESET = Path(__file__).resolve().parents[3] / "presets" / "toy_push_cpu.json"


@pytest.mark.slow
def test_two_workers_write_one_dataset_with_disjoint_episodes_and_resume(tmp_path: Path) -> None:
    out = tmp_path / "parallel"
    coarse = SimSpec.of(rollout_substeps=1, rollout_solver_iterations=4)
    settings = CollectSettings(samples=300, tiles=4, shard_samples=100, sim=coarse)
    manifest = collect_parallel(load_preset(PRESET), settings, out, workers=2)
    workers = [load_manifest(out / "workers" / f"{i:02d}") for i in range(2)]
    for part in workers:  # each worker collected with the parent's settings, not the defaults
        assert (part.planner["rollout_substeps"], part.planner["rollout_solver_iterations"]) == (1, 4)
    assert manifest.samples == sum(w.samples for w in workers) >= 300
    assert all(w.samples >= 150 for w in workers)
    assert workers[0].seed != workers[1].seed
    _, arrays = read_dataset(out)  # every shard, through the merged manifest, checksums verified
    episodes = np.unique(arrays["episode_id"])
    first = episodes[episodes < WORKER_EPISODE_STRIDE]
    second = episodes[episodes >= WORKER_EPISODE_STRIDE]
    assert len(first) and len(second)
    assert manifest.statistics.finished_episodes == sum(w.statistics.finished_episodes for w in workers)
    again = collect_parallel(load_preset(PRESET), settings, out, workers=2)  # resumes: target met, nothing new
    assert again.samples == manifest.samples and len(again.shards) == len(manifest.shards)


def test_one_device_per_worker_is_required() -> None:
    with pytest.raises(ValueError, match="one per worker"):
        collect_parallel(load_preset(PRESET), CollectSettings(samples=10, tiles=1), Path("/nonexistent"), 2, ["cuda:0"])


def test_gpus_all_means_one_worker_per_visible_device() -> None:
    assert gpu_devices("all", 4) == ["cuda:0", "cuda:1", "cuda:2", "cuda:3"]
    assert gpu_devices("2", 4) == ["cuda:0", "cuda:1"]
    for spec, available, message in (("all", 0, "no CUDA device"), ("5", 4, r"\[1, 4\]"), ("most", 2, "'all'")):
        with pytest.raises(ValueError, match=message):
            gpu_devices(spec, available)


def test_collect_with_gpus_on_a_machine_without_them_names_the_problem(tmp_path: Path) -> None:
    command = [sys.executable, "-m", "workbench.cli", "collect", "--preset", str(PRESET), "--dataset-samples", "10",
               "--gpus", "all", "--backend", "warp", "--out", str(tmp_path / "ds")]  # fmt: skip
    result = subprocess.run(command, capture_output=True, text=True, timeout=120)
    if torch.cuda.is_available():
        pytest.skip("this machine has CUDA devices")
    assert result.returncode != 0 and "no CUDA device is visible" in result.stderr
    assert not (tmp_path / "ds").exists()


def test_a_worker_job_reaches_the_worker_whole_and_nothing_else_is_read(tmp_path: Path) -> None:
    coarse = CollectSettings(samples=10, tiles=1, sim=SimSpec.of(rollout_substeps=1, rollout_solver_iterations=4))
    job = WorkerJob(load_preset(PRESET), coarse, tmp_path)
    assert worker.decode(worker.encode(job)) == job
    with pytest.raises(TypeError, match="WorkerJob"):
        worker.decode(pickle.dumps({"samples": 10}))


@pytest.mark.slow
def test_torchrun_on_two_nodes_collects_one_dataset_that_rank_0_merges(tmp_path: Path) -> None:
    """Two "nodes" on localhost, one rank each, joined by torchrun's static rendezvous: each
    rank is one worker with its seed and episode ids, and rank 0 merges the manifest."""
    out = tmp_path / "torchrun"
    port = free_port()
    collect = ["-m", "workbench.cli", "collect", "--preset", str(PRESET), "--dataset-samples", "200",
               "--tiles", "4", "--shard-samples", "100", "--out", str(out)]  # fmt: skip
    launch = [sys.executable, "-m", "torch.distributed.run", "--nnodes", "2", "--nproc-per-node", "1",
              "--master-addr", "127.0.0.1", "--master-port", str(port)]  # fmt: skip
    nodes = [
        subprocess.Popen([*launch, "--node-rank", str(rank), *collect], stdout=PIPE, stderr=PIPE, text=True)
        for rank in (0, 1)
    ]
    outputs = [node.communicate(timeout=600) for node in nodes]
    assert [node.returncode for node in nodes] == [0, 0], [err[-2000:] for _, err in outputs]
    merged = json.loads(outputs[0][0][outputs[0][0].index("{") :])
    assert merged["workers"] == 2 and "{" not in outputs[1][0]
    workers = [load_manifest(out / "workers" / f"{i:02d}") for i in range(2)]
    manifest, arrays = read_dataset(out)
    assert manifest.samples == merged["samples"] == sum(w.samples for w in workers) >= 200
    assert workers[0].seed != workers[1].seed
    episodes = np.unique(arrays["episode_id"])
    assert (episodes < WORKER_EPISODE_STRIDE).any() and (episodes >= WORKER_EPISODE_STRIDE).any()


def test_workers_collected_on_other_physics_are_not_merged_into_one_dataset(tmp_path: Path) -> None:
    from rl.dataset import save_manifest
    from workbench.collection.collect import collect
    from workbench.collection.parallel import merge_workers, worker_folder, worker_settings
    from workbench.presets import load_preset

    settings = CollectSettings(samples=60, tiles=4, shard_samples=60, progress=False)
    parts = [worker_folder(tmp_path, i) for i in range(2)]
    for index, part in enumerate(parts):
        collect(load_preset(PRESET), worker_settings(settings, index, 2), part)
    other = load_manifest(parts[1])
    save_manifest(parts[1], other.model_copy(update={"libraries": {**other.libraries, "mujoco-warp": "0.0.1"}}))
    with pytest.raises(DatasetError, match="on other physics"):
        merge_workers(tmp_path, parts)
