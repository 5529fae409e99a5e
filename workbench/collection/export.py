"""`smpc2rl export DATASET --to npz|hdf5|minari|rerun`.

- npz: every field, concatenated, plus the manifest as JSON text.
- hdf5: one dataset per field, the manifest as a file attribute (h5py).
- minari: the offline-RL standard; one Minari episode per stored episode, observations
  as a Dict space {actor, critic}, written under `out` (MINARI_DATASETS_PATH), with the
  task's Gymnasium spec (`tasks.gym_env`), so `recover_environment()` rebuilds the task.
- rerun: a `.rrd` recording that replays each episode on its own timeline: the robot's
  base and bodies and the object, placed by the task's own model from the stored qpos
  (each robot's joints are its own: a pusher on two slide joints, a legged robot on a
  free joint), the actions as scalars, and the contact mode as text.
h5py and minari are optional (`pip install smpc2rl[export]`).

An export is written beside its target and renamed into place, never inside the
dataset's own folder, and never over an existing file or folder unless `force`. Even
with `force` it replaces only a regular file (npz, hdf5, rerun) or a folder an earlier
export wrote (minari; it holds `EXPORT_MARKER`): a device, a pipe, a link or a folder
of someone else's is refused, naming the path.
"""

from __future__ import annotations

import os
import shutil
import stat
import tempfile
from collections.abc import Callable
from pathlib import Path

import numpy as np

from rl.dataset import DatasetError, Manifest, read_dataset
from tasks.base import ContactMode
from tasks.files import kind_of, replace_atomic
from tasks.registry import make_task

# The file every folder an export writes holds: what marks a folder as `--force`-replaceable.
EXPORT_MARKER = ".smpc2rl-export"


def _episodes(arrays: dict[str, np.ndarray]) -> list[np.ndarray]:
    """Index arrays of each episode, in step order."""
    order = np.lexsort((arrays["step"], arrays["episode_id"]))
    ids = arrays["episode_id"][order]
    breaks = np.flatnonzero(np.diff(ids)) + 1
    return np.split(order, breaks)


def export_npz(manifest: Manifest, arrays: dict[str, np.ndarray], out: Path) -> None:
    with open(out, "wb") as stream:  # a stream: numpy adds no suffix of its own
        np.savez_compressed(stream, manifest=np.array(manifest.model_dump_json()), **arrays)


def export_hdf5(manifest: Manifest, arrays: dict[str, np.ndarray], out: Path) -> None:
    import h5py

    with h5py.File(out, "w") as archive:
        archive.attrs["manifest"] = manifest.model_dump_json()
        for key, value in arrays.items():
            archive.create_dataset(key, data=value, compression="gzip")


def minari_id(manifest: Manifest) -> str:
    return f"smpc2rl/{manifest.task.replace('_', '-')}/{manifest.preset_name.replace('_', '-')}-v0"


def _optimizer_name(planner: dict) -> str:
    """The update rule a manifest records: a name in older datasets, a nested config now."""
    optimizer = planner.get("optimizer", "ps")
    return optimizer["name"] if isinstance(optimizer, dict) else str(optimizer)


def export_minari(manifest: Manifest, arrays: dict[str, np.ndarray], out: Path) -> None:
    """Writes the Minari folder tree under `out` (its MINARI_DATASETS_PATH)."""
    import gymnasium as gym
    import minari
    from minari.data_collector import EpisodeBuffer

    from tasks.gym_env import env_spec

    os.environ["MINARI_DATASETS_PATH"] = str(out)
    dataset_id = minari_id(manifest)
    actor_size = arrays["actor_obs"].shape[1]
    critic_size = arrays["critic_obs"].shape[1]
    observation_space = gym.spaces.Dict(
        {
            "actor": gym.spaces.Box(-np.inf, np.inf, (actor_size,), np.float32),
            "critic": gym.spaces.Box(-np.inf, np.inf, (critic_size,), np.float32),
        }
    )
    action_space = gym.spaces.Box(-1.0, 1.0, (arrays["action"].shape[1],), np.float32)
    buffers = []
    for number, index in enumerate(_episodes(arrays)):  # Minari wants ids 0, 1, 2, ...
        observations = {
            "actor": np.concatenate([arrays["actor_obs"][index], arrays["next_actor_obs"][index[-1:]]]),
            "critic": np.concatenate([arrays["critic_obs"][index], arrays["next_critic_obs"][index[-1:]]]),
        }
        buffers.append(
            EpisodeBuffer(
                id=number,
                observations=observations,
                actions=arrays["action"][index],
                rewards=arrays["reward"][index].tolist(),
                terminations=arrays["terminated"][index].tolist(),
                truncations=arrays["truncated"][index].tolist(),
            )
        )
    minari.create_dataset_from_buffers(
        dataset_id=dataset_id,
        buffer=buffers,
        env=env_spec(manifest.task, "actor_critic", manifest.task_config),
        observation_space=observation_space,
        action_space=action_space,
        algorithm_name=f"SMPC ({_optimizer_name(manifest.planner)}), preset {manifest.preset_hash}",
        author="smpc2rl",
        description=f"SMPC expert demonstrations for {manifest.task} (sparse reward), code {manifest.code_version}",
    )


class ScenePoses:
    """World positions of a task's robot base, robot bodies and object, from a qpos row."""

    def __init__(self, task_name: str) -> None:
        import mujoco

        task = make_task(task_name)
        self._mujoco = mujoco
        self.model = task.build_model()
        self.data = mujoco.MjData(self.model)
        self.base = self.model.body(task.robot.base_body).id
        self.bodies = np.flatnonzero(self.model.body_rootid == self.model.body_rootid[self.base])
        self.object = self.model.body(task.object_body).id if task.object_body is not None else None

    def __call__(self, qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        self.data.qpos[:] = qpos
        self._mujoco.mj_kinematics(self.model, self.data)
        xpos = self.data.xpos
        target = None if self.object is None else xpos[self.object].copy()
        return xpos[self.base].copy(), xpos[self.bodies].copy(), target


def export_rerun(manifest: Manifest, arrays: dict[str, np.ndarray], out: Path) -> None:
    import rerun as rr

    recording = rr.RecordingStream(application_id=f"smpc2rl-{manifest.task}")
    recording.save(str(out))
    modes = [mode.name.lower() for mode in ContactMode]
    poses = ScenePoses(manifest.task)
    for index in _episodes(arrays):
        episode = int(arrays["episode_id"][index[0]])
        root = f"episode_{episode}"
        for row in index:
            recording.set_time("step", sequence=int(arrays["step"][row]))
            recording.set_time("time", duration=float(arrays["step"][row]) * manifest.control_dt_s)
            base, bodies, target = poses(arrays["qpos"][row])
            recording.log(f"{root}/robot/base", rr.Points3D([base], radii=0.08, colors=[[230, 180, 30]]))
            recording.log(f"{root}/robot/bodies", rr.Points3D(bodies, radii=0.03, colors=[[200, 160, 40]]))
            if target is not None:
                recording.log(f"{root}/object", rr.Points3D([target], radii=0.1, colors=[[160, 80, 30]]))
            for axis, value in enumerate(arrays["action"][row]):
                recording.log(f"{root}/action/{axis}", rr.Scalars(float(value)))
            recording.log(f"{root}/contact_mode", rr.TextLog(modes[int(arrays["contact_mode"][row])]))
    recording.flush()
    recording.disconnect()  # closes the file before it is renamed


EXPORTERS = {
    "npz": (export_npz, ".npz"),
    "hdf5": (export_hdf5, ".h5"),
    "minari": (export_minari, ""),
    "rerun": (export_rerun, ".rrd"),
}


def export_target(dataset: Path, to: str, out: Path | None) -> Path:
    """Where the export will be: numpy's habit of adding `.npz` is applied here, so the
    path reported is the path written."""
    _, suffix = EXPORTERS[to]
    if out is None:
        return dataset.with_name(f"{dataset.name}-export-{to}{suffix}")
    if to == "npz" and out.suffix != ".npz":
        return out.with_name(out.name + ".npz")
    return out


def export_dataset(dataset: str | Path, to: str, out: str | Path | None = None, force: bool = False) -> Path:
    """Export `dataset`; returns the path written (for minari, the dataset's folder in `out`)."""
    dataset = Path(dataset).resolve()
    exporter, _ = EXPORTERS[to]
    target = export_target(dataset, to, Path(out) if out is not None else None)
    if target.resolve().is_relative_to(dataset.resolve()):
        raise DatasetError(f"export --out {target} lies inside the dataset {dataset}: choose a path outside it")
    manifest, arrays = read_dataset(dataset)
    written = target / minari_id(manifest) if to == "minari" else target
    if to == "minari" and target.exists() and not target.is_dir():
        raise DatasetError(f"export --out {target} is a file; a Minari export is a folder: choose another path")
    _refuse_foreign(written, folder=to == "minari")
    if os.path.lexists(written) and not force:
        raise DatasetError(f"{written} exists: pass --force to replace it, or choose another --out")
    try:
        if to == "minari":
            _replace_folder(target, minari_id(manifest), lambda scratch: exporter(manifest, arrays, scratch))
        else:
            replace_atomic(target, lambda scratch: exporter(manifest, arrays, scratch))
    except OSError as error:
        raise DatasetError(f"cannot write {written}: {error.strerror or error}") from None
    return written


def _refuse_foreign(path: Path, folder: bool) -> None:
    """Refuse, `force` or not, to replace what is at `path` unless it is what an export
    writes there: a regular file, or (`folder`) a folder holding `EXPORT_MARKER`. A
    rename over a device node would turn it into a file; a folder of the user's own
    would be deleted."""
    try:
        mode = os.lstat(path).st_mode
    except FileNotFoundError:
        return
    if folder and stat.S_ISDIR(mode):
        if (path / EXPORT_MARKER).is_file():
            return
        raise DatasetError(
            f"export --out {path} is a folder this program did not write (no {EXPORT_MARKER} in it): "
            "not replaced, --force or not; choose another --out"
        )
    if not folder and stat.S_ISREG(mode):
        return
    wanted = "a folder of an earlier export" if folder else "a regular file"
    raise DatasetError(
        f"export --out {path} is {kind_of(mode)}, not {wanted}: not replaced, --force or not; choose another --out"
    )


def _replace_folder(root: Path, inner: str, write: Callable[[Path], None]) -> None:
    """Have `write(scratch)` build a tree in a scratch folder beside `root`, then move its
    `inner` folder, marked with `EXPORT_MARKER`, to `root / inner` (replacing an older
    export: the caller asked to, and checked it is one)."""
    root.mkdir(parents=True, exist_ok=True)
    scratch = Path(tempfile.mkdtemp(dir=root.parent, prefix=f".{root.name}.", suffix=".partial"))
    try:
        write(scratch)
        (scratch / inner / EXPORT_MARKER).write_text("written by smpc2rl export; --force may replace this folder\n")
        folder = root / inner
        folder.parent.mkdir(parents=True, exist_ok=True)
        if folder.exists():
            shutil.rmtree(folder)
        os.replace(scratch / inner, folder)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
