"""Tiled expert collection, Algorithm 1 of the paper: `smpc2rl collect`.

M tiles each hold one episode. Every replan broadcasts each tile's state to its K
sample worlds, samples splines around the tile's warm start, simulates the horizon,
picks the elite per tile and commits its first N_e steps *from the rollout itself*
(the observations, rewards and end state were recorded while simulating, so nothing is
simulated twice). A tile whose episode ends starts a new one; the steps of an episode
are kept only if it ended in success. Samples are staged with their episode id and
written in shards once their episode is known to have succeeded, so a shard never
holds part of an episode and a killed run loses only unfinished work.

One process collects into a folder at a time (`tasks.locks`): a second collection
into it, from a terminal or the page, is refused while the first lives. A resume first
checks every stored shard against its checksum and refuses another preset or seed; a
finished collection is left untouched. A tile whose every rollout went unstable ends
its episode as invalid (counted, never stored), and a teacher that finishes
`max_episodes_without_success` episodes in a row without a success stops the run with
`TeacherStalled`: more of the same would never reach the target.

With rollout options (`SimSpec.rollout`, the `--rollout-*` flags of
`smpc2rl collect`) the sample worlds use other physics, and since the committed steps are
the elite rollout's own, so do the stored transitions; the manifest records the options
and a resume refuses other ones. With policy starts (`collect --from-policy`, recovery
data) each episode begins where a trained policy hands over (`collection.handover`); the
manifest records the policy by its content, and a resume refuses another.

Everything is batched over tiles; the only per-step Python is the loop over the
horizon inside the planner.
"""

from __future__ import annotations

import logging
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from costs.registry import cost_model
from rl.dataset import (
    ContactFilter,
    DatasetError,
    FieldSpec,
    Manifest,
    load_manifest,
    save_manifest,
    verify_shards,
    write_shard,
)
from rl.provenance import provenance
from tasks.base import ContactMode
from tasks.env import Env
from tasks.locks import folder_lock
from tasks.progress import PROGRESS_FILE, Progress, write_progress
from tasks.registry import make_task
from tasks.robots.base import CONTROL_DT
from workbench.collection.handover import Handover, PolicyStarts
from workbench.planning.assembly import assemble
from workbench.planning.seeds import HANDOVER_SEED_OFFSET, SEED_STRIDE
from workbench.planning.sim_spec import CPU_SIM, SimSpec
from workbench.presets import Preset

log = logging.getLogger(__name__)


class TeacherStalled(ValueError):
    """The preset's teacher keeps failing: collecting on would never reach the target."""


@dataclass(frozen=True)
class CollectSettings:
    samples: int
    tiles: int
    sim: SimSpec = CPU_SIM  # where the plant and the sample worlds run (a torchrun rank: its own device)
    seed: int = 0
    shard_samples: int = 20_000
    progress: bool = True
    first_episode_id: int = 0  # workers of one parallel collection use disjoint ranges
    # A teacher that succeeds 1 time in 20 fails 100 in a row with probability 0.6%.
    max_episodes_without_success: int = 100
    contact_filter: ContactFilter | None = None  # keep only episodes of these contact modes (default: the preset's)
    policy_starts: PolicyStarts | None = None  # episodes begin where this policy hands over (`handover`)


def _schema(env: Env) -> dict[str, FieldSpec]:
    actor, critic = env.observe()
    d = env.action_size
    return {
        "actor_obs": FieldSpec(dtype="float32", shape=(actor.shape[1],), description="noisy actor observation"),
        "critic_obs": FieldSpec(dtype="float32", shape=(critic.shape[1],), description="exact critic observation"),
        "action": FieldSpec(dtype="float32", shape=(d,), description="high-level delta action in [-1, 1]"),
        "reward": FieldSpec(dtype="float32", shape=(), description="sparse reward"),
        "terminated": FieldSpec(dtype="bool", shape=(), description="success or crash"),
        "truncated": FieldSpec(dtype="bool", shape=(), description="time limit"),
        "next_actor_obs": FieldSpec(dtype="float32", shape=(actor.shape[1],), description=""),
        "next_critic_obs": FieldSpec(dtype="float32", shape=(critic.shape[1],), description=""),
        "episode_id": FieldSpec(dtype="int64", shape=(), description="unique within the dataset"),
        "step": FieldSpec(dtype="int32", shape=(), description="step index within the episode"),
        "contact_mode": FieldSpec(dtype="int8", shape=(), description="tasks.base.ContactMode after the step"),
        "smpc_cost": FieldSpec(dtype="float32", shape=(), description="weighted dense cost of the step"),
        "qpos": FieldSpec(dtype="float32", shape=(env.model.nq,), description="plant qpos after the step, for replay"),
    }


class Collector:
    def __init__(self, preset: Preset, settings: CollectSettings, out: Path, manifest: Manifest) -> None:
        """`manifest`: what `open_dataset` gave for `out`."""
        self.preset = preset
        self.settings = settings
        self.out = out
        task = make_task(preset.task, preset.task_config)
        m = settings.tiles
        self.manifest = manifest
        seed = settings.seed + SEED_STRIDE * len(self.manifest.shards)  # a resumed run draws new episodes
        cost = cost_model(preset.task, preset.weights)
        self.assembly = assemble(
            task,
            cost,
            preset.planner,
            tiles=m,
            sim=settings.sim,
            seed=seed,
        )
        self.starts, self.rollouts, self.smpc = self.assembly.plant, self.assembly.rollouts, self.assembly.smpc
        if not self.manifest.fields:
            self.manifest.fields = _schema(self.starts)
            object_body = task.object_body
            if object_body is not None:
                joint = self.starts.model.body(object_body).jntadr[0]
                self.manifest.object_qpos_address = int(self.starts.model.jnt_qposadr[joint])
        self.handover = None
        if settings.policy_starts is not None:
            self.handover = Handover(settings.policy_starts, preset.task, seed + HANDOVER_SEED_OFFSET)
        self.episode_steps = torch.zeros(m, dtype=torch.long, device=self.starts.device)
        if self.handover is not None:
            self.episode_steps[:] = self.handover.advance(self.starts, torch.arange(m))
        self.tile_state = self.starts.get_state()
        self.actor, self.critic = self.starts.observe()
        self.contact_filter = manifest.contact_filter
        self.mode_steps = torch.zeros(m, len(ContactMode), device=self.starts.device)  # this episode's, per tile
        self.episode = self._new_episode_ids(m)
        self.staged: list[dict[str, torch.Tensor]] = []
        self.succeeded: list[int] = []
        self.episodes_since_success = 0

    def _new_episode_ids(self, count: int) -> torch.Tensor:
        first = self.manifest.next_episode_id
        self.manifest.next_episode_id += count
        return torch.arange(first, first + count, device=self.starts.device)

    def run(self) -> Manifest:
        target = self.settings.samples
        started = time.perf_counter()
        collected_before = self.manifest.samples
        self.bar = tqdm(
            total=target, initial=collected_before, unit="sample",
            disable=not self.settings.progress, file=sys.stderr, dynamic_ncols=True,
        )  # fmt: skip
        while self.manifest.samples < target:
            self._replan()
            if self._staged_success_samples() >= min(self.settings.shard_samples, target - self.manifest.samples):
                self._flush()
            if self.settings.progress:
                self._progress(started, collected_before)
            if self.episodes_since_success >= self.settings.max_episodes_without_success:
                self._stall()
        self.bar.close()
        return self.manifest

    def _stall(self) -> None:
        """Keep what succeeded so far, then stop with a message that says what to change."""
        if self.succeeded:
            self._flush()
        if self.manifest.shards:
            save_manifest(self.out, self.manifest)
        statistics = self.manifest.statistics
        filtered = ""
        if self.contact_filter is not None:
            filtered = (
                f", {statistics.dropped_by_contact_filter} successes dropped by the contact filter "
                f"{list(self.contact_filter.modes)} >= {self.contact_filter.min_share:.0%}"
            )
        raise TeacherStalled(
            f"the teacher of preset {self.preset.name} finished {self.episodes_since_success} episodes in a row "
            f"without a kept success ({statistics.successful_episodes} of {statistics.finished_episodes} "
            f"succeeded so far, {statistics.invalid_episodes} invalid{filtered}); {self.manifest.samples} of "
            f"{self.settings.samples} samples stored in {self.out}. Tune the preset (`smpc2rl plan --preset ...`), "
            f"loosen the filter or raise --max-episodes-without-success"
        )

    def _replan(self) -> None:
        plan = self.smpc.plan(self.tile_state, record=True)
        steps = plan.executed
        n_e = self.smpc.config.execution_steps
        done = steps["terminated"] | steps["truncated"]  # (M, N_e)
        rows = torch.arange(len(done), device=done.device)
        invalid = torch.isinf(plan.costs[rows, plan.elite])  # every rollout of the tile was invalid
        # A step is committed if no earlier step of its tile ended the episode.
        ended_before = torch.cumsum(done.int(), dim=1) - done.int()
        valid = ended_before == 0
        finished = done.any(dim=1) | invalid
        previous_actor = torch.cat([self.actor[:, None], steps["actor_obs"][:, :-1]], dim=1)
        previous_critic = torch.cat([self.critic[:, None], steps["critic_obs"][:, :-1]], dim=1)
        step_index = self.episode_steps[:, None] + torch.arange(n_e, device=valid.device)
        chunk = {
            "actor_obs": previous_actor,
            "critic_obs": previous_critic,
            "action": plan.actions[:, :n_e],
            "reward": steps["reward"],
            "terminated": steps["terminated"],
            "truncated": steps["truncated"],
            "next_actor_obs": steps["actor_obs"],
            "next_critic_obs": steps["critic_obs"],
            "episode_id": self.episode[:, None].expand(-1, n_e),
            "step": step_index,
            "contact_mode": steps["contact_mode"],
            "smpc_cost": steps["smpc_cost"],
            "qpos": steps["qpos"],
        }
        self.staged.append({key: value[valid].cpu() for key, value in chunk.items()})
        modes = torch.nn.functional.one_hot(steps["contact_mode"].long(), len(ContactMode)) * valid[..., None]
        self.mode_steps += modes.sum(dim=1).to(self.mode_steps)
        statistics = self.manifest.statistics
        # Episode outcomes of tiles that finished within this chunk.
        last = torch.argmax(done.int(), dim=1)
        success = finished & ~invalid & steps["success"][rows, last]
        kept = success & self._in_filter()
        lengths = self.episode_steps + last + 1
        statistics.finished_episodes += int(finished.sum())
        statistics.successful_episodes += int(success.sum())
        statistics.invalid_episodes += int(invalid.sum())
        statistics.dropped_by_contact_filter += int((success & ~kept).sum())
        statistics.completion_times_s.extend((lengths[success].float() * CONTROL_DT).tolist())
        self.succeeded.extend(self.episode[kept].tolist())
        self.episodes_since_success = 0 if kept.any() else self.episodes_since_success + int(finished.sum())
        if invalid.any():
            log.warning("%d episode(s) invalid: every rollout went unstable", int(invalid.sum()))
        # Advance: finished tiles start new episodes, the others continue from the elite.
        self.tile_state = plan.state_after_execution
        self.actor, self.critic = steps["actor_obs"][:, -1].clone(), steps["critic_obs"][:, -1].clone()
        self.episode_steps += n_e
        restart = torch.nonzero(finished).flatten()
        if restart.numel():
            actor, critic = self.starts.reset(restart)
            self.episode_steps[restart] = 0
            if self.handover is not None:
                self.episode_steps[restart] = self.handover.advance(self.starts, restart)
                actor, critic = self.starts.observe()
            self.tile_state[restart] = self.starts.get_state(restart)
            self.actor[restart], self.critic[restart] = actor[restart], critic[restart]
            self.episode[restart] = self._new_episode_ids(restart.numel())
            self.mode_steps[restart] = 0
            self.smpc.reset_warm_start(restart)
            self.assembly.share_objects(restart)

    def _in_filter(self) -> torch.Tensor:
        """Per tile: whether its episode so far passes the dataset's contact filter."""
        if self.contact_filter is None:
            return torch.ones(len(self.mode_steps), dtype=torch.bool, device=self.mode_steps.device)
        chosen = [ContactMode[name.upper()] for name in self.contact_filter.modes]
        contact = self.mode_steps[:, ContactMode.NONE + 1 :].sum(dim=1)
        share = self.mode_steps[:, chosen].sum(dim=1) / contact.clamp_min(1)
        return (contact > 0) & (share >= self.contact_filter.min_share)

    def _staged_success_samples(self) -> int:
        if not self.staged or not self.succeeded:
            return 0
        keep = torch.tensor(self.succeeded)
        return sum(int(torch.isin(part["episode_id"], keep).sum()) for part in self.staged)

    def _flush(self) -> None:
        """Write the samples of succeeded episodes; drop failed ones; keep unfinished ones."""
        staged = {key: torch.cat([part[key] for part in self.staged]) for key in self.staged[0]}
        succeeded = torch.tensor(self.succeeded, dtype=torch.long)
        finished_ids = torch.tensor(sorted(set(staged["episode_id"].tolist()) - set(self.episode.tolist())))
        keep = torch.isin(staged["episode_id"], succeeded)
        pending = ~torch.isin(staged["episode_id"], finished_ids) & ~keep
        arrays = {key: value[keep].numpy().astype(self.manifest.fields[key].dtype) for key, value in staged.items()}
        order = np.lexsort((arrays["step"], arrays["episode_id"]))
        arrays = {key: value[order] for key, value in arrays.items()}
        counts = self.manifest.statistics.contact_mode_counts
        stored = np.bincount(arrays["contact_mode"].astype(np.int64), minlength=len(ContactMode))
        for mode in ContactMode:
            counts[mode.name.lower()] = counts.get(mode.name.lower(), 0) + int(stored[mode])
        write_shard(self.out, self.manifest, arrays, episodes=len(self.succeeded))
        self.staged = [{key: value[pending] for key, value in staged.items()}]
        self.succeeded = []

    def _progress(self, started: float, before: int) -> None:
        elapsed = time.perf_counter() - started
        collected = self.manifest.samples
        pending = self._staged_success_samples()
        rate = (collected - before + pending) / max(elapsed, 1e-9)
        remaining = max(0, self.settings.samples - collected - pending)
        statistics = self.manifest.statistics
        eta = remaining / rate if rate else None
        report = Progress(
            done=collected + pending,
            total=self.settings.samples,
            unit="samples",
            rate_per_s=rate,
            eta_s=eta,
            success_rate=statistics.success_rate,
            stage=f"{statistics.finished_episodes} episodes",
        )
        write_progress(self.out / PROGRESS_FILE, report)  # what the workbench's job panel reads
        self.bar.update(collected + pending - self.bar.n)
        self.bar.set_postfix_str(f"{statistics.finished_episodes} episodes, success {statistics.success_rate:.0%}")


def open_dataset(preset: Preset, settings: CollectSettings, out: Path) -> Manifest:
    """The manifest to collect into: a new one, or the one at `out` once its shards are
    verified and its preset, seed and contact filter are this run's."""
    contact_filter = settings.contact_filter or preset.contact_filter
    task = make_task(preset.task, preset.task_config)
    if contact_filter is not None and task.object_body is None:
        raise ValueError(f"contact_filter: task {preset.task} has no object, so every step's contact mode is none")
    if settings.policy_starts is not None and task.config.deployment.active:
        raise ValueError("policy_starts: the preset randomises deployment latency, which a handover cannot carry")
    if not (out / "manifest.json").exists():
        out.mkdir(parents=True, exist_ok=True)
        return Manifest(
            task=preset.task,
            task_config=preset.task_config,
            preset_name=preset.name,
            preset_hash=preset.content_hash,
            planner={**preset.planner.model_dump(), **settings.sim.rollout.record()},
            seed=settings.seed,
            **provenance(),
            control_dt_s=CONTROL_DT,
            object_qpos_address=None,
            contact_filter=contact_filter,
            policy_starts=settings.policy_starts.record() if settings.policy_starts else None,
            fields={},
            next_episode_id=settings.first_episode_id,
        )
    manifest = load_manifest(out)
    if manifest.preset_hash != preset.content_hash or manifest.task != preset.task:
        raise DatasetError(
            f"{out} holds a dataset of preset {manifest.preset_name} ({manifest.preset_hash}); "
            f"this run is {preset.name} ({preset.content_hash}): choose another --out"
        )
    if manifest.seed != settings.seed:
        raise DatasetError(
            f"{out} was collected with --seed {manifest.seed}, not {settings.seed}: resume it with "
            f"--seed {manifest.seed} or choose another --out"
        )
    asked = settings.sim.rollout.named()
    recorded = {name: manifest.planner.get(name) for name in asked}
    if recorded != asked:
        raise DatasetError(
            f"{out} was collected with rollout options {recorded}, not {asked}: resume it with those "
            f"or choose another --out"
        )
    if manifest.contact_filter != contact_filter:
        raise DatasetError(
            f"{out} was collected with contact filter {manifest.contact_filter}, not {contact_filter}: resume it "
            "with that filter or choose another --out"
        )
    starts = settings.policy_starts
    if (manifest.policy_starts is not None or starts is not None) and (
        starts is None or not starts.same_policy(manifest.policy_starts)
    ):
        recorded = manifest.policy_starts.model_dump() if manifest.policy_starts else None
        asked = starts.record().model_dump() if starts else None
        raise DatasetError(
            f"{out} was collected with policy starts {recorded}, not {asked}: resume it with that policy "
            "(the same file content) and handover limit, or choose another --out"
        )
    verify_shards(out, manifest)
    return manifest


def collect(preset: Preset, settings: CollectSettings, out: Path) -> Manifest:
    """Collect into `out` until it holds `settings.samples`; rerun after a kill to resume.
    Holds `out`'s lock throughout: two writers would interleave shards and manifests. A
    finished dataset is only checked, without the lock, so a read-only store serves too."""
    if (out / "manifest.json").exists() and load_manifest(out).samples >= settings.samples:
        return open_dataset(preset, settings, out)
    with folder_lock(out):
        manifest = open_dataset(preset, settings, out)
        if manifest.samples >= settings.samples:
            return manifest  # finished: nothing is simulated and nothing rewritten
        manifest = Collector(preset, settings, out, manifest).run()
        save_manifest(out, manifest)
        return manifest
