"""`smpc2rl export DATASET --to npz|hdf5|minari|rerun`.

- npz: every field, concatenated, plus the manifest as JSON text.
- hdf5: one dataset per field, the manifest as a file attribute (h5py).
- minari: the offline-RL standard; one Minari episode per stored episode, observations
  as a Dict space {actor, critic}, written under `out` (MINARI_DATASETS_PATH), with the
  task's Gymnasium spec (`tasks.gym_env`), so `recover_environment()` rebuilds the task.
- rerun: a `.rrd` recording that replays each episode on its own timeline: base and
  object positions from the stored qpos, the goal-relative actions as scalars, and the
  contact mode as text.
h5py and minari are optional (`pip install smpc2rl[export]`).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from tasks.base import ContactMode
from workbench.dataset import Manifest, read_dataset


def _episodes(arrays: dict[str, np.ndarray]) -> list[np.ndarray]:
    """Index arrays of each episode, in step order."""
    order = np.lexsort((arrays["step"], arrays["episode_id"]))
    ids = arrays["episode_id"][order]
    breaks = np.flatnonzero(np.diff(ids)) + 1
    return np.split(order, breaks)


def export_npz(manifest: Manifest, arrays: dict[str, np.ndarray], out: Path) -> Path:
    np.savez_compressed(out, manifest=np.array(manifest.model_dump_json()), **arrays)
    return out


def export_hdf5(manifest: Manifest, arrays: dict[str, np.ndarray], out: Path) -> Path:
    import h5py

    with h5py.File(out, "w") as archive:
        archive.attrs["manifest"] = manifest.model_dump_json()
        for key, value in arrays.items():
            archive.create_dataset(key, data=value, compression="gzip")
    return out


def export_minari(manifest: Manifest, arrays: dict[str, np.ndarray], out: Path) -> Path:
    import gymnasium as gym
    import minari
    from minari.data_collector import EpisodeBuffer

    from tasks.gym_env import env_spec

    os.environ["MINARI_DATASETS_PATH"] = str(out)
    dataset_id = f"smpc2rl/{manifest.task.replace('_', '-')}/{manifest.preset_name.replace('_', '-')}-v0"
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
        env=env_spec(manifest.task, "actor_critic"),
        observation_space=observation_space,
        action_space=action_space,
        algorithm_name=f"SMPC ({manifest.planner['optimizer']}), preset {manifest.preset_hash}",
        author="smpc2rl",
        description=f"SMPC expert demonstrations for {manifest.task} (sparse reward), code {manifest.code_version}",
    )
    return out / dataset_id


def export_rerun(manifest: Manifest, arrays: dict[str, np.ndarray], out: Path) -> Path:
    import rerun as rr

    recording = rr.RecordingStream(application_id=f"smpc2rl-{manifest.task}")
    recording.save(str(out))
    modes = [mode.name.lower() for mode in ContactMode]
    for index in _episodes(arrays):
        episode = int(arrays["episode_id"][index[0]])
        root = f"episode_{episode}"
        for row in index:
            recording.set_time("step", sequence=int(arrays["step"][row]))
            recording.set_time("time", duration=float(arrays["step"][row]) * manifest.control_dt_s)
            qpos = arrays["qpos"][row]
            recording.log(f"{root}/robot/base", rr.Points3D([qpos[:3]], radii=0.08, colors=[[230, 180, 30]]))
            if manifest.object_qpos_address is not None:
                start = manifest.object_qpos_address
                recording.log(
                    f"{root}/object", rr.Points3D([qpos[start : start + 3]], radii=0.1, colors=[[160, 80, 30]])
                )
            for axis, value in enumerate(arrays["action"][row]):
                recording.log(f"{root}/action/{axis}", rr.Scalars(float(value)))
            recording.log(f"{root}/contact_mode", rr.TextLog(modes[int(arrays["contact_mode"][row])]))
    recording.flush()
    return out


EXPORTERS = {
    "npz": (export_npz, ".npz"),
    "hdf5": (export_hdf5, ".h5"),
    "minari": (export_minari, ""),
    "rerun": (export_rerun, ".rrd"),
}


def export_dataset(dataset: str | Path, to: str, out: str | Path | None = None) -> Path:
    dataset = Path(dataset)
    exporter, suffix = EXPORTERS[to]
    manifest, arrays = read_dataset(dataset)
    target = Path(out) if out else dataset.with_name(f"{dataset.name}-export-{to}{suffix}")
    target.parent.mkdir(parents=True, exist_ok=True)
    return exporter(manifest, arrays, target)
