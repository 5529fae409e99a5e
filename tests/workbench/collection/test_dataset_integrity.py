"""What a collection stores can be trusted: a resume checks what is there and refuses a
foreign seed, a finished run is left alone, statistics count stored steps only, a stuck
teacher and unstable physics are reported, and exports never clobber anything."""

from __future__ import annotations

import os
import shutil
import signal
import stat
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from rl.dataset import DatasetError, load_manifest, read_dataset
from tasks.registry import make_task
from tasks.robots.pusher import PUSHER_HEIGHT
from tasks.sim.mujoco_backend import MujocoSimulator
from workbench.cli.main import main
from workbench.collection.collect import Collector, CollectSettings, TeacherStalled, collect, open_dataset
from workbench.collection.export import ScenePoses, export_dataset
from workbench.planning.smpc import PlannerConfig
from workbench.presets import Preset, save_preset

SMALL = PlannerConfig(samples_per_tile=16, horizon_steps=30, control_points=6, execution_steps=10)
SETTINGS = CollectSettings(samples=120, tiles=4, shard_samples=40, progress=False)


@pytest.fixture(scope="module")
def preset() -> Preset:
    return Preset(name="toy_integrity", task="toy_push", planner=SMALL)


@pytest.fixture(scope="module")
def dataset(preset: Preset, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("data") / "toy"
    collect(preset, SETTINGS, out)
    return out


def _copy(dataset: Path, tmp_path: Path) -> Path:
    copy = tmp_path / "copy"
    shutil.copytree(dataset, copy)
    return copy


def test_resume_refuses_a_corrupt_shard(preset: Preset, dataset: Path, tmp_path: Path) -> None:
    copy = _copy(dataset, tmp_path)
    manifest = load_manifest(copy)
    shard = copy / manifest.shards[0].file
    payload = bytearray(shard.read_bytes())
    payload[-100] ^= 0xFF
    shard.write_bytes(bytes(payload))
    with pytest.raises(DatasetError, match=r"shard_00000\.npz is corrupt"):
        collect(preset, CollectSettings(samples=manifest.samples + 40, tiles=4, progress=False), copy)


def test_resume_refuses_another_seed(preset: Preset, dataset: Path) -> None:
    with pytest.raises(DatasetError, match="collected with --seed 0, not 7"):
        open_dataset(preset, CollectSettings(samples=1000, tiles=4, seed=7), dataset)


def test_rerunning_a_finished_collection_changes_nothing(preset: Preset, dataset: Path, tmp_path: Path) -> None:
    copy = _copy(dataset, tmp_path)
    before = (copy / "manifest.json").read_bytes()
    collect(preset, SETTINGS, copy)
    collect(preset, SETTINGS, copy)
    assert (copy / "manifest.json").read_bytes() == before


def test_contact_mode_counts_cover_the_stored_steps_only(dataset: Path) -> None:
    manifest, arrays = read_dataset(dataset)
    counts = manifest.statistics.contact_mode_counts
    assert sum(counts.values()) == manifest.samples
    assert counts["arm"] == int((arrays["contact_mode"] == 1).sum())


def test_a_teacher_that_never_succeeds_stops_with_a_message(tmp_path: Path) -> None:
    hopeless = Preset(
        name="toy_hopeless",
        task="toy_push",
        planner=SMALL,
        task_config={"success_radius_m": 1e-6, "time_limit_s": 0.4},  # 20 steps, never close enough
    )
    settings = CollectSettings(samples=50, tiles=4, progress=False, max_episodes_without_success=8)
    with pytest.raises(TeacherStalled, match="finished 8 episodes in a row without a kept success"):
        collect(hopeless, settings, tmp_path / "hopeless")


def test_unstable_physics_is_flagged_once_and_cleared() -> None:
    model = make_task("toy_push").build_model()
    sim = MujocoSimulator(model, nworld=2, nthread=1)
    sim.qvel[1] = 1e30
    sim.step()
    assert sim.unstable().tolist() == [False, True]  # MuJoCo reset the world: its numbers are finite
    sim.clear_overflow()
    sim.step()
    assert not sim.unstable().any() and not sim.overflow().any()  # an old warning is not news


def test_a_tile_whose_rollouts_all_go_unstable_is_an_invalid_episode(preset: Preset, tmp_path: Path) -> None:
    settings = CollectSettings(samples=10, tiles=2, progress=False)
    out = tmp_path / "unstable"
    collector = Collector(preset, settings, out, open_dataset(preset, settings, out))
    episode = int(collector.episode[0])
    collector.tile_state[0, collector.starts.sim.layout.slices["qvel"]] = 1e30
    collector._replan()
    statistics = collector.manifest.statistics
    assert statistics.invalid_episodes == 1 and statistics.finished_episodes >= 1
    assert episode not in collector.succeeded and int(collector.episode[0]) != episode


def test_exports_never_overwrite_the_dataset_or_a_file_without_force(dataset: Path, tmp_path: Path) -> None:
    manifest = (dataset / "manifest.json").read_bytes()
    with pytest.raises(DatasetError, match="inside the dataset"):
        export_dataset(dataset, "npz", dataset / "manifest.json")
    assert (dataset / "manifest.json").read_bytes() == manifest
    existing = tmp_path / "taken.h5"
    existing.write_text("keep me")
    with pytest.raises(DatasetError, match="pass --force"):
        export_dataset(dataset, "hdf5", existing)
    assert existing.read_text() == "keep me"
    assert export_dataset(dataset, "hdf5", existing, force=True) == existing and existing.stat().st_size > 100
    assert not list(tmp_path.glob(".*partial"))


def _device(tmp_path: Path) -> Path:
    if os.geteuid() != 0:
        pytest.skip("only root makes device nodes")
    path = tmp_path / "null.npz"
    os.mknod(path, 0o666 | stat.S_IFCHR, os.makedev(1, 3))  # /dev/null's numbers
    return path


def _pipe(tmp_path: Path) -> Path:
    os.mkfifo(tmp_path / "pipe.npz")
    return tmp_path / "pipe.npz"


def _link(tmp_path: Path) -> Path:
    (tmp_path / "link.npz").symlink_to("/dev/full")
    return tmp_path / "link.npz"


NOT_FILES = {"character device": _device, "named pipe": _pipe, "symbolic link": _link}


@pytest.mark.parametrize("kind", list(NOT_FILES))
def test_force_never_replaces_what_is_not_a_regular_file(
    dataset: Path, tmp_path: Path, kind: str, capsys: pytest.CaptureFixture
) -> None:
    target = NOT_FILES[kind](tmp_path)
    before = os.lstat(target)
    assert main(["export", str(dataset), "--to", "npz", "--out", str(target), "--force"]) == 2
    err = capsys.readouterr().err
    assert f"export --out {target} is a {kind}, not a regular file: not replaced, --force or not" in err
    assert "Traceback" not in err
    after = os.lstat(target)
    assert (after.st_mode, after.st_ino) == (before.st_mode, before.st_ino)


def test_force_replaces_a_minari_export_but_no_other_folder(dataset: Path, tmp_path: Path) -> None:
    out = tmp_path / "minari"
    written = export_dataset(dataset, "minari", out)
    assert export_dataset(dataset, "minari", out, force=True) == written  # an export of ours: replaced
    foreign = tmp_path / "foreign"
    mine = foreign / written.relative_to(out)
    mine.mkdir(parents=True)
    (mine / "notes.txt").write_text("keep me")
    with pytest.raises(DatasetError, match=rf"export --out {mine} is a folder this program did not write"):
        export_dataset(dataset, "minari", foreign, force=True)
    assert (mine / "notes.txt").read_text() == "keep me"


def test_npz_export_reports_the_path_it_wrote(dataset: Path, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    assert main(["export", str(dataset), "--to", "npz", "--out", str(tmp_path / "x" / "noext")]) == 0
    written = tmp_path / "x" / "noext.npz"
    assert f"wrote {written}" in capsys.readouterr().out and written.is_file()
    assert not (tmp_path / "x" / "noext").exists()


def test_minari_into_an_existing_file_is_a_clear_error(dataset: Path, tmp_path: Path, capsys) -> None:
    target = tmp_path / "file"
    target.write_text("")
    assert main(["export", str(dataset), "--to", "minari", "--out", str(target)]) == 2
    assert "is a file; a Minari export is a folder" in capsys.readouterr().err


@pytest.mark.parametrize("fmt", ["npz", "hdf5", "minari", "rerun"])
def test_a_read_only_target_is_a_clear_error(dataset: Path, tmp_path: Path, fmt: str, capsys) -> None:
    if os.geteuid() == 0:
        folder = Path("/proc/smpc2rl-read-only")  # root writes anywhere but in /proc
    else:
        folder = tmp_path / "locked"
        folder.mkdir()
        folder.chmod(0o555)
    assert main(["export", str(dataset), "--to", fmt, "--out", str(folder / "out")]) == 2
    err = capsys.readouterr().err
    assert "cannot write" in err and "Traceback" not in err


def test_files_get_the_users_normal_permissions(preset: Preset, dataset: Path, tmp_path: Path) -> None:
    previous = os.umask(0o022)
    try:
        frozen = save_preset(preset, tmp_path / "presets")
        exported = export_dataset(dataset, "npz", tmp_path / "export.npz")
        out = tmp_path / "fresh"
        collect(preset, CollectSettings(samples=20, tiles=4, shard_samples=20), out)
    finally:
        os.umask(previous)
    for path in (frozen, exported, out / "manifest.json", out / "progress.json", out / "shards" / "shard_00000.npz"):
        assert path.stat().st_mode & 0o777 == 0o644, path


def test_rerun_draws_the_pusher_from_its_two_slide_joints(dataset: Path) -> None:
    _, arrays = read_dataset(dataset)
    qpos = arrays["qpos"][5]
    base, bodies, puck = ScenePoses("toy_push")(qpos)
    np.testing.assert_allclose(base[:2], qpos[:2], atol=1e-6)
    assert base[2] == pytest.approx(PUSHER_HEIGHT / 2 + 0.001)  # not qpos[2], the puck's x
    np.testing.assert_allclose(puck, qpos[2:5], atol=1e-6)
    assert len(bodies) >= 1


@pytest.mark.slow
def test_killed_after_shards_exist_resumes_verified_and_refuses_another_seed(preset: Preset, tmp_path: Path) -> None:
    preset_path = save_preset(preset, tmp_path / "presets")
    out = tmp_path / "killed"
    command = [sys.executable, "-m", "workbench.cli", "collect", "--preset", str(preset_path),
               "--dataset-samples", "300", "--tiles", "4", "--shard-samples", "40", "--out", str(out)]  # fmt: skip
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not (out / "shards" / "shard_00002.npz").exists():
        time.sleep(0.05)  # poll until three shards exist, then kill
    os.kill(process.pid, signal.SIGKILL)
    process.wait()
    before = load_manifest(out)
    assert len(before.shards) >= 2 and before.samples < 300
    other = subprocess.run([*command, "--seed", "3"], capture_output=True, text=True, timeout=120, check=False)
    assert other.returncode == 2 and "collected with --seed 0, not 3" in other.stderr
    assert "Traceback" not in other.stderr
    finished = subprocess.run(command, capture_output=True, text=True, timeout=300, check=False)
    assert finished.returncode == 0, finished.stderr
    manifest, arrays = read_dataset(out)
    assert manifest.samples >= 300 and manifest.seed == 0
    assert [s.sha256 for s in manifest.shards[: len(before.shards)]] == [s.sha256 for s in before.shards]
    pairs = set(zip(arrays["episode_id"].tolist(), arrays["step"].tolist(), strict=True))
    assert len(pairs) == len(arrays["reward"])
    assert sum(manifest.statistics.contact_mode_counts.values()) == manifest.samples
