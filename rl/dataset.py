"""The expert dataset on disk: a folder of shards and one manifest.

    DATASET/
      manifest.json          pydantic `Manifest`: provenance, field schema, shards, stats
      shards/shard_00000.npz one array per field, samples along axis 0

A shard is written to a temporary file and renamed into place, then the manifest is
rewritten the same way; the manifest lists only complete shards, each with its sha256,
so a killed collection leaves no half-shard behind and resumes after the last listed
one, and a corrupted shard is caught when it is read. A sample is one 50 Hz transition
of a successful SMPC episode (failed episodes are discarded before they reach a shard).
"""

from __future__ import annotations

import hashlib
import io
from pathlib import Path
from typing import Any, Literal, get_args

import numpy as np
import torch
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from rl.completion import completion_times
from tasks.files import FileRefused, read_document, write_atomic, write_bytes_atomic
from tasks.strict import StrictModel

FORMAT_VERSION = 1
MANIFEST = "manifest.json"


class DatasetError(RuntimeError):
    """A dataset folder that is missing, foreign to this run, or corrupt; says which file."""


class FieldSpec(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")
    dtype: str
    shape: tuple[int, ...]
    description: str = ""


class ShardRecord(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")
    file: str
    samples: int
    episodes: int
    sha256: str


FilterMode = Literal["arm", "legs", "body", "mixed"]  # ContactMode's names, less none
FILTER_MODES: tuple[str, ...] = get_args(FilterMode)


class ContactFilter(StrictModel):
    """Which teacher episodes a dataset keeps, by contact mode (the paper's Q4: data that
    mixes contact modes trains worse). An episode is kept when at least `min_share` of
    its executed steps with contact are in `modes`; one that never touched the object is
    not."""

    modes: tuple[FilterMode, ...] = Field(min_length=1, description="the modes to keep")
    min_share: float = Field(
        default=0.8, gt=0, le=1, description="least share of an episode's contact steps in those modes"
    )


class PolicyStartsRecord(StrictModel):
    """Where a recovery dataset's episodes began: a trained policy ran each one first and
    handed over to the teacher (`workbench.collection.handover`)."""

    checkpoint: str = Field(description="the policy's checkpoint, as it was given")
    checkpoint_sha256: str = Field(description="its content: what a resume must match")
    max_steps: int = Field(ge=1, description="the most control steps the policy ran before handing over")


class Statistics(BaseModel):
    """The teacher's record, over every episode the collection finished."""

    model_config = ConfigDict(extra="forbid")
    finished_episodes: int = 0
    successful_episodes: int = 0
    invalid_episodes: int = Field(default=0, description="ended by unstable physics in the plant (not successes)")
    completion_times_s: list[float] = Field(default_factory=list)
    contact_mode_counts: dict[str, int] = Field(default_factory=dict, description="over the stored steps only")
    dropped_by_contact_filter: int = Field(
        default=0, description="successful episodes left out by the dataset's contact filter"
    )

    @property
    def success_rate(self) -> float:
        return self.successful_episodes / self.finished_episodes if self.finished_episodes else 0.0

    def summary(self) -> dict[str, Any]:
        times = np.asarray(self.completion_times_s)
        total = sum(self.contact_mode_counts.values())
        shares = {k: round(v / total, 4) for k, v in self.contact_mode_counts.items()} if total else {}
        histogram, edges = np.histogram(times, bins=10) if times.size else (np.zeros(0), np.zeros(0))
        return {
            "teacher_success_rate": round(self.success_rate, 4),
            "finished_episodes": self.finished_episodes,
            "successful_episodes": self.successful_episodes,
            "invalid_episodes": self.invalid_episodes,
            **completion_times(self.completion_times_s).rounded(),
            "completion_time_histogram": {"counts": histogram.tolist(), "edges_s": np.round(edges, 3).tolist()},
            "contact_mode_shares": shares,
            **({"dropped_by_contact_filter": self.dropped_by_contact_filter} if self.dropped_by_contact_filter else {}),
        }


class Manifest(BaseModel):
    model_config = ConfigDict(extra="forbid")
    format_version: int = FORMAT_VERSION
    task: str
    task_config: dict[str, Any] = Field(
        default_factory=dict, description="the preset's overrides of the task's config (older datasets: none)"
    )
    preset_name: str
    preset_hash: str
    planner: dict[str, Any]
    seed: int
    code_version: str
    libraries: dict[str, str | None] = Field(
        default_factory=dict, description="physics and learning library versions it was collected with (rl.provenance)"
    )
    control_dt_s: float
    object_qpos_address: int | None = Field(description="first qpos index of the object's free joint, for replay")
    contact_filter: ContactFilter | None = Field(default=None, description="the episodes kept by contact mode")
    policy_starts: PolicyStartsRecord | None = Field(
        default=None,
        description="episodes began where this policy handed over to the teacher (recovery data); their "
        "completion times count from the episode's start, the policy's steps included",
    )
    fields: dict[str, FieldSpec]
    shards: list[ShardRecord] = Field(default_factory=list)
    next_episode_id: int = 0
    statistics: Statistics = Field(default_factory=Statistics)

    @property
    def samples(self) -> int:
        return sum(shard.samples for shard in self.shards)

    @property
    def episodes(self) -> int:
        return sum(shard.episodes for shard in self.shards)


def load_manifest(folder: Path) -> Manifest:
    """The manifest of the dataset in `folder`; any reason it cannot be used (missing,
    not a regular file, too large, truncated, not this schema) is a `DatasetError` naming
    the file."""
    path = folder / MANIFEST
    if not path.exists():
        raise DatasetError(f"{folder} is not a dataset: {path} is missing")
    try:
        return Manifest.model_validate_json(read_document(path))
    except FileRefused as error:
        raise DatasetError(f"dataset manifest {error}") from None
    except UnicodeDecodeError as error:
        raise DatasetError(f"dataset manifest {path} is not UTF-8 text (byte {error.start})") from None
    except OSError as error:
        raise DatasetError(f"dataset manifest {path} cannot be read: {error.strerror or error}") from None
    except ValidationError as error:
        entries = error.errors()
        if entries[0]["type"] == "json_invalid":
            raise DatasetError(f"dataset manifest {path} is not valid JSON (truncated?): {entries[0]['msg']}") from None
        problems = "; ".join(f"{'.'.join(map(str, entry['loc']))}: {entry['msg']}" for entry in entries[:3])
        raise DatasetError(f"dataset manifest {path} is not a manifest this version reads: {problems}") from None


def save_manifest(folder: Path, manifest: Manifest) -> None:
    write_atomic(folder / MANIFEST, manifest.model_dump_json(indent=1) + "\n")


def write_shard(folder: Path, manifest: Manifest, arrays: dict[str, np.ndarray], episodes: int) -> ShardRecord:
    """Write one shard atomically and list it in the manifest (also written atomically)."""
    missing = set(manifest.fields) - set(arrays)
    if missing:
        raise DatasetError(f"shard lacks fields {sorted(missing)}")
    name = f"shards/shard_{len(manifest.shards):05d}.npz"
    buffer = io.BytesIO()
    np.savez(buffer, **{key: arrays[key] for key in manifest.fields})
    payload = buffer.getvalue()
    write_bytes_atomic(folder / name, payload)
    record = ShardRecord(
        file=name,
        samples=len(next(iter(arrays.values()))),
        episodes=episodes,
        sha256=hashlib.sha256(payload).hexdigest(),
    )
    manifest.shards.append(record)
    save_manifest(folder, manifest)
    return record


def _checked_payload(folder: Path, record: ShardRecord) -> bytes:
    path = folder / record.file
    try:
        payload = path.read_bytes()
    except FileNotFoundError:
        raise DatasetError(f"shard {path} is listed in the manifest but missing") from None
    if hashlib.sha256(payload).hexdigest() != record.sha256:
        raise DatasetError(f"shard {path} is corrupt: its sha256 does not match the manifest")
    return payload


def verify_shards(folder: Path, manifest: Manifest) -> None:
    """Check every listed shard against its checksum (before a resume builds on them)."""
    for record in manifest.shards:
        _checked_payload(folder, record)


def read_shard(folder: Path, record: ShardRecord) -> dict[str, np.ndarray]:
    with np.load(io.BytesIO(_checked_payload(folder, record))) as archive:
        return {key: archive[key] for key in archive.files}


def read_dataset(folder: str | Path) -> tuple[Manifest, dict[str, np.ndarray]]:
    """Every field, all shards concatenated, each shard checked against its hash."""
    folder = Path(folder)
    manifest = load_manifest(folder)
    shards = [read_shard(folder, record) for record in manifest.shards]
    if not shards:
        raise DatasetError(f"dataset {folder} has no complete shard yet")
    return manifest, {key: np.concatenate([shard[key] for shard in shards]) for key in manifest.fields}


def load_replay(folder: str | Path, device: torch.device | str = "cpu") -> dict[str, torch.Tensor]:
    """The dataset as torch tensors on `device`, ready to seed a replay buffer."""
    _, arrays = read_dataset(folder)
    return {key: torch.from_numpy(value).to(device) for key, value in arrays.items()}


def joined_replays(first: dict[str, torch.Tensor], second: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """Two datasets' transitions as one expert buffer, the second's episode ids moved past
    the first's: n-step returns and the return floor follow episodes by id, and two
    collections number theirs from the same start."""
    if first.keys() != second.keys() or any(first[k].shape[1:] != second[k].shape[1:] for k in first):
        raise DatasetError("the two datasets hold different fields or shapes: not one task's transitions")
    offset = int(first["episode_id"].max()) + 1 - int(second["episode_id"].min())
    moved = {**second, "episode_id": second["episode_id"] + offset}
    return {key: torch.cat([first[key], moved[key]]) for key in first}
