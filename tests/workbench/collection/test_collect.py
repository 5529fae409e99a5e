"""Tiled collection and the dataset format: what gets stored, resumption after a kill,
corruption detection, and every export format read back by its own library."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from rl.dataset import ContactFilter, DatasetError, load_manifest, load_replay, read_dataset
from tasks.base import ContactMode
from tasks.locks import LOCK_FILE
from tests.workbench.polling import until
from workbench.cli.main import main
from workbench.collection.collect import CollectSettings, TeacherStalled, collect
from workbench.collection.export import export_dataset
from workbench.planning.smpc import PlannerConfig
from workbench.presets import Preset, save_preset

SMALL = PlannerConfig(samples_per_tile=16, horizon_steps=30, control_points=6, execution_steps=10)


@pytest.fixture(scope="module")
def toy_preset(tmp_path_factory: pytest.TempPathFactory) -> tuple[Preset, Path]:
    preset = Preset(name="toy_small", task="toy_push", planner=SMALL)
    return preset, save_preset(preset, tmp_path_factory.mktemp("presets"))


@pytest.fixture(scope="module")
def toy_dataset(toy_preset: tuple[Preset, Path], tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("data") / "toy"
    collect(toy_preset[0], CollectSettings(samples=300, tiles=4, shard_samples=100, progress=False), out)
    return out


def test_collection_stores_only_complete_successful_episodes(toy_dataset: Path) -> None:
    manifest, arrays = read_dataset(toy_dataset)
    assert manifest.samples == len(arrays["reward"]) >= 300
    assert len(manifest.shards) >= 3
    for episode in np.unique(arrays["episode_id"]):
        rows = np.flatnonzero(arrays["episode_id"] == episode)
        steps = arrays["step"][rows]
        np.testing.assert_array_equal(steps, np.arange(len(rows)))  # complete, in order
        assert arrays["terminated"][rows[-1]] and arrays["reward"][rows[-1]] == 0.0  # ends in success
        assert not arrays["terminated"][rows[:-1]].any()
        # consecutive transitions chain: next obs of step t is the obs of step t+1
        np.testing.assert_array_equal(arrays["next_critic_obs"][rows[:-1]], arrays["critic_obs"][rows[1:]])
    assert set(np.unique(arrays["reward"])) <= {0.0, -1.0}
    summary = manifest.statistics.summary()
    assert summary["teacher_success_rate"] > 0.8 and summary["completion_time_mean_s"] > 0
    assert summary["contact_mode_shares"]["arm"] > 0


def test_dataset_loads_into_torch_in_one_call(toy_dataset: Path) -> None:
    replay = load_replay(toy_dataset)
    assert replay["actor_obs"].dtype.is_floating_point and replay["action"].shape[1] == 2
    assert len(replay["reward"]) == load_manifest(toy_dataset).samples


def test_corrupt_shard_is_detected(toy_dataset: Path, tmp_path: Path) -> None:
    copy = tmp_path / "copy"
    subprocess.run(["cp", "-r", str(toy_dataset), str(copy)], check=True)
    shard = copy / load_manifest(copy).shards[1].file
    payload = bytearray(shard.read_bytes())
    payload[-100] ^= 0xFF
    shard.write_bytes(bytes(payload))
    with pytest.raises(DatasetError, match=r"shard_00001\.npz is corrupt"):
        read_dataset(copy)


def test_resuming_into_another_presets_dataset_is_refused(toy_dataset: Path) -> None:
    other = Preset(name="toy_other", task="toy_push", planner=SMALL, weights={"effort": 0.5})
    with pytest.raises(DatasetError, match="choose another --out"):
        collect(other, CollectSettings(samples=10, tiles=2, progress=False), toy_dataset)


@pytest.mark.parametrize("fmt", ["npz", "hdf5", "minari", "rerun"])
def test_every_export_format_round_trips(toy_dataset: Path, tmp_path: Path, fmt: str) -> None:
    _, arrays = read_dataset(toy_dataset)
    episodes = len(np.unique(arrays["episode_id"]))
    out = tmp_path / f"export.{fmt}"
    path = export_dataset(toy_dataset, fmt, out)
    if fmt == "npz":
        with np.load(path) as archive:
            np.testing.assert_array_equal(archive["action"], arrays["action"])
            assert json.loads(str(archive["manifest"]))["task"] == "toy_push"
    elif fmt == "hdf5":
        import h5py

        with h5py.File(path) as archive:
            np.testing.assert_array_equal(archive["critic_obs"][:], arrays["critic_obs"])
    elif fmt == "minari":
        import minari

        os.environ["MINARI_DATASETS_PATH"] = str(out)
        dataset = minari.load_dataset("smpc2rl/toy-push/toy-small-v0")
        assert dataset.total_episodes == episodes and dataset.total_steps == len(arrays["reward"])
    else:
        from rerun.chunk import RrdReader

        entities = RrdReader(str(path)).store().schema().entity_paths()
        logged = {str(entity).split("/")[1] for entity in entities if "episode_" in str(entity)}
        assert len(logged) == episodes
        assert any(str(entity).endswith("/object") for entity in entities)


@pytest.mark.slow
def test_killed_collection_resumes_without_loss_or_duplicates(toy_preset: tuple[Preset, Path], tmp_path: Path) -> None:
    _, preset_path = toy_preset
    out = tmp_path / "killed"
    command = [sys.executable, "-m", "workbench.cli", "collect", "--preset", str(preset_path),
               "--dataset-samples", "400", "--tiles", "4", "--shard-samples", "60", "--out", str(out)]  # fmt: skip
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not (out / "shards" / "shard_00001.npz").exists():
        time.sleep(0.05)  # poll for the second shard, then kill mid-run
    os.kill(process.pid, signal.SIGKILL)
    process.wait()
    before = load_manifest(out)
    assert len(before.shards) >= 1 and before.samples < 400
    finished = subprocess.run(command, capture_output=True, text=True, timeout=300, check=False)
    assert finished.returncode == 0, finished.stderr
    manifest, arrays = read_dataset(out)
    assert manifest.samples >= 400
    assert [s.sha256 for s in manifest.shards[: len(before.shards)]] == [s.sha256 for s in before.shards]
    pairs = set(zip(arrays["episode_id"].tolist(), arrays["step"].tolist(), strict=True))
    assert len(pairs) == len(arrays["reward"]), "a sample was stored twice"
    assert not list((out / "shards").glob("*.partial"))


def test_a_second_collection_into_a_folder_in_use_is_refused_until_the_first_dies(
    toy_preset: tuple[Preset, Path], tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    _, preset_path = toy_preset
    out = tmp_path / "shared"
    first = subprocess.Popen(
        [sys.executable, "-m", "workbench.cli", "collect", "--preset", str(preset_path),
         "--dataset-samples", "1000000", "--tiles", "2", "--out", str(out)],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    try:
        lock = out / LOCK_FILE
        until(lambda: lock.is_file() and lock.read_text() == f"{first.pid}\n", 120, "the first collection's lock")
        second = ["collect", "--preset", str(preset_path), "--dataset-samples", "20", "--tiles", "2", "--out", str(out)]
        assert main(second) == 2
        err = capsys.readouterr().err
        assert f"error: {out} is in use by another process (pid {first.pid};" in err and "Traceback" not in err
    finally:
        first.kill()
        first.wait()
    assert main(second) == 0  # the dead holder's lock blocks no one
    assert load_manifest(out).samples >= 20


@pytest.mark.slow
def test_collects_spot_reach_on_cpu(tmp_path: Path) -> None:
    preset = Preset(name="reach_small", task="spot_reach", planner=PlannerConfig(samples_per_tile=16))
    manifest = collect(preset, CollectSettings(samples=200, tiles=2, progress=False), tmp_path / "reach")
    assert manifest.samples >= 200 and manifest.statistics.successful_episodes >= 1


def test_a_contact_filter_keeps_only_episodes_mostly_in_its_modes(
    toy_preset: tuple[Preset, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The toy pushes with its one part ("arm"): filtering on it keeps episodes, each of
    them mostly arm contact; the filter is recorded, shown and pinned for a resume."""
    preset = toy_preset[0]
    out = tmp_path / "arm"
    settings = CollectSettings(samples=200, tiles=4, shard_samples=100, progress=False)
    arm = ContactFilter(modes=("arm",), min_share=0.9)
    manifest = collect(preset, replace(settings, contact_filter=arm), out)
    assert manifest.contact_filter == arm and load_manifest(out).contact_filter == arm
    _, data = read_dataset(out)
    for episode in np.unique(data["episode_id"]):
        modes = data["contact_mode"][data["episode_id"] == episode]
        touching = modes[modes != ContactMode.NONE]
        assert touching.size and np.mean(touching == ContactMode.ARM) >= 0.9
    with pytest.raises(DatasetError, match="contact filter"):
        collect(preset, replace(settings, samples=400, contact_filter=ContactFilter(modes=("arm", "body"))), out)
    assert main(["dataset-info", str(out)]) == 0
    shown = json.loads(capsys.readouterr().out)
    assert shown["contact_filter"] == {"modes": ["arm"], "min_share": 0.9}
    assert Preset(name="f", task="toy_push", contact_filter=arm).content_hash != preset.content_hash


def test_a_filter_nothing_passes_stops_the_run_saying_how_many_it_dropped(
    toy_preset: tuple[Preset, Path], tmp_path: Path
) -> None:
    legs = CollectSettings(
        samples=200, tiles=4, progress=False, max_episodes_without_success=4,
        contact_filter=ContactFilter(modes=("legs",)),
    )  # fmt: skip
    with pytest.raises(TeacherStalled, match=r"successes dropped by the contact filter \['legs'\] >= 80%"):
        collect(toy_preset[0], legs, tmp_path / "legs")
    with pytest.raises(ValueError, match="contact_filter: task spot_reach has no object"):
        collect(Preset(name="r", task="spot_reach"), legs, tmp_path / "reach")
