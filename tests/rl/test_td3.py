"""TD3's parts and the paper's switches: bounded critic, TD target (termination versus
truncation), expert mixing and its phase-out, asymmetric inputs, sparse rewards only,
checkpoints that resume, and the train/eval commands on the toy task."""

from __future__ import annotations

import importlib.util
import json
import logging
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from pydantic import ValidationError

from rl import agent as agent_module
from rl import precision as precision_module
from rl.agent import TD3Agent
from rl.config import TD3Config, for_task
from rl.dataset import DatasetError, load_replay
from rl.episodes import EpisodeLog, slow_tail
from rl.evaluation import Evaluation, evaluate
from rl.networks import Critic
from rl.precision import effective_precision
from rl.trainer import Trainer
from tasks.env import Env
from tasks.registry import make_task
from workbench.planning.same_episodes import paired
from workbench.presets import Preset, save_preset

SMALL = {
    "num_envs": 8, "batch_size": 64, "gradient_steps": 1, "buffer_size": 10_000, "actor_hidden": (32,),
    "critic_hidden": (32,), "eval_interval": 10, "eval_episodes": 4, "learning_starts": 2, "checkpoint_interval": 10,
}  # fmt: skip


def _trainer(tmp_path: Path, expert: Path | None, **overrides: object) -> Trainer:
    config = TD3Config(**{**SMALL, **overrides})
    data = load_replay(expert) if expert is not None else None
    return Trainer(make_task("toy_push"), config, tmp_path / "run", expert=data, device="cpu")


def test_defaults_are_the_papers_table_two_with_the_g1_override() -> None:
    config = TD3Config()
    assert (config.buffer_size, config.gradient_steps, config.batch_size) == (2**24, 8, 8192)
    assert (config.gamma, config.tau, config.actor_lr, config.critic_lr) == (0.99, 0.005, 3e-4, 1e-4)
    assert (config.policy_delay, config.smoothing_noise, config.reward_scale) == (2, 0.05, 0.01)
    assert (config.action_regularization, config.phase_out_threshold) == (5e-4, 0.1)
    g1 = for_task("g1_box_push")  # declared by the task (Task.training_overrides)
    assert (g1.critic_lr, g1.action_regularization) == (5e-4, 8e-4)
    assert for_task("g1_box_push", critic_lr=1e-3).critic_lr == 1e-3  # the preset's own setting wins
    assert for_task("spot_box_push").critic_lr == config.critic_lr
    with pytest.raises(ValueError, match="task='nope' must be one of"):
        for_task("nope")
    with pytest.raises(ValidationError, match="batch_size"):
        TD3Config(batch_size=0)


def test_bounded_critic_stays_inside_the_return_bounds_for_any_input() -> None:
    q_min = -2 * 0.01 / (1 - 0.99)
    critic = Critic(6, 2, (64, 64), q_min=q_min, reward_scale=0.01)
    for scale in (1.0, 1e3, 1e6):
        observation = torch.randn(512, 6) * scale
        action = torch.randn(512, 2) * scale
        with torch.no_grad():
            for q in critic(observation, action):
                assert float(q.min()) >= q_min - 1e-6 and float(q.max()) <= 0.0
    with torch.no_grad():  # the bias starts it near one step's scaled reward, not mid-range
        for layer in (critic.q1[-1], critic.q2[-1]):
            layer.weight.zero_()
            layer.bias.zero_()
        q1, _ = critic(torch.randn(4, 6), torch.randn(4, 2))
        torch.testing.assert_close(q1, torch.full((4,), -0.01), atol=1e-4, rtol=0)
        unbounded = Critic(6, 2, (64,), q_min=None, reward_scale=0.01)
        assert float(unbounded(torch.randn(64, 6) * 1e4, torch.randn(64, 2) * 1e4)[0].abs().max()) > 2.0


def test_termination_stops_the_bootstrap_and_truncation_does_not(tmp_path: Path) -> None:
    agent = _trainer(tmp_path, None, smoothing_noise=0.0).agent  # deterministic targets
    n = 4
    actor_size = agent.actor.normalizer.mean.shape[0]
    critic_size = agent.critic.normalizer.mean.shape[0]
    batch = {
        "actor_obs": torch.zeros(n, actor_size), "critic_obs": torch.zeros(n, critic_size),
        "action": torch.zeros(n, 2), "next_actor_obs": torch.zeros(n, actor_size),
        "next_critic_obs": torch.zeros(n, critic_size), "reward": torch.tensor([0.0, -1.0, -1.0, -200.0]),
        "terminated": torch.tensor([1.0, 0.0, 0.0, 1.0]),  # success, running, truncated-by-time, crash
        "discount": torch.full((n,), 0.99),
    }  # fmt: skip
    target = agent.td_target(batch)
    bootstrap = agent.td_target({**batch, "reward": torch.zeros(n), "terminated": torch.zeros(n)})
    assert float(target[0]) == 0.0 and float(target[3]) == pytest.approx(-2.0)  # r c only
    torch.testing.assert_close(target[1:3], -0.01 + bootstrap[1:3])  # r c + gamma min Q'


def test_expert_mixing_fills_half_the_batch_until_phase_out(
    tmp_path: Path, expert: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    trainer = _trainer(tmp_path, expert, batch_size=100)
    for _ in range(3):
        trainer.explore()
    trainer.expert.data["reward"][:] = 7.0  # a sentinel no online transition can carry
    batch = trainer.replay.sample(trainer.mixing, trainer.agent.generator)
    assert int((batch["reward"] == 7.0).sum()) == 50
    # null: never, even after an evaluation that solves every episode
    monkeypatch.setattr("rl.trainer.evaluate", lambda *args: Evaluation(1.0, 0.5, 0.0, 4, (0.5,) * 4))
    trainer.config = trainer.config.model_copy(update={"phase_out_threshold": None})
    trainer._evaluate_and_log(0.0, 0, 0)
    assert trainer.mixing
    monkeypatch.undo()
    trainer.config = trainer.config.model_copy(update={"phase_out_threshold": 0.0})
    trainer._evaluate_and_log(0.0, 0, 0)  # success >= 0 passes the threshold
    assert not trainer.mixing
    assert int((trainer.replay.sample(trainer.mixing, trainer.agent.generator)["reward"] == 7.0).sum()) == 0
    ablated = _trainer(tmp_path / "b", expert, expert_mixing=False)
    assert ablated.expert is None and not ablated.mixing


@pytest.mark.parametrize("floor", [False, True])
def test_recovery_data_kept_apart_keeps_its_share_of_every_batch_past_the_phase_out(
    tmp_path: Path, expert: Path, floor: bool
) -> None:
    data = load_replay(expert)
    config = TD3Config(**{**SMALL, "batch_size": 100, "recovery_fraction": 0.2, "expert_return_floor": floor})
    trainer = Trainer(make_task("toy_push"), config, tmp_path / "run", expert=data, recovery=data, device="cpu")
    for _ in range(3):
        trainer.explore()
    trainer.expert.data["reward"][:] = 7.0  # sentinels no online transition can carry
    trainer.recovery.data["reward"][:] = 9.0
    for mixing, expert_rows in ((True, 50), (False, 0)):  # before and after the phase-out
        batch = trainer.replay.sample(mixing, trainer.agent.generator)
        assert len(batch["reward"]) == 100 and ("return_to_go" in batch) == floor
        assert int((batch["reward"] == 7.0).sum()) == expert_rows and int((batch["reward"] == 9.0).sum()) == 20
        if floor:  # online rows have no known return; the teachers' rows keep theirs
            online = (batch["reward"] != 7.0) & (batch["reward"] != 9.0)
            assert bool(torch.isinf(batch["return_to_go"][online]).all())
            assert bool(torch.isfinite(batch["return_to_go"][~online]).all())
    trainer.save(tmp_path / "run" / "checkpoint.pt")
    joined = TD3Config(**{**SMALL, "batch_size": 100})
    with pytest.raises(ValueError, match=r"trained with recovery_fraction=0.2, not 0.0"):
        Trainer(make_task("toy_push"), joined, tmp_path / "run", expert=data, device="cpu").load(
            tmp_path / "run" / "checkpoint.pt"
        )
    plain = TD3Config(**SMALL)
    with pytest.raises(ValueError, match=r"needs training\.recovery_fraction > 0"):
        Trainer(make_task("toy_push"), plain, tmp_path / "x", expert=data, recovery=data, device="cpu")
    with pytest.raises(ValueError, match=r"recovery_fraction=0\.2 needs a recovery dataset"):
        Trainer(make_task("toy_push"), config, tmp_path / "y", expert=data, device="cpu")
    for settings, message in (
        ({"recovery_fraction": 0.5}, r"expert_fraction=0.5 \+ recovery_fraction=0.5 leave no row"),
        ({"batch_size": 512, "recovery_fraction": 0.4995}, "leave no row of a batch_size=512 batch"),
        ({"batch_size": 64, "recovery_fraction": 0.005}, "gives no row of a batch_size=64 batch"),
    ):
        with pytest.raises(ValidationError, match=message):
            TD3Config(**settings)


def test_asymmetric_critic_sees_exact_observations_actor_noisy_ones(tmp_path: Path) -> None:
    asymmetric = _trainer(tmp_path, None).agent
    symmetric = _trainer(tmp_path / "s", None, asymmetric=False).agent
    actor_size = asymmetric.actor.normalizer.mean.shape[0]
    assert asymmetric.critic.normalizer.mean.shape[0] > actor_size  # critic obs carry more
    assert symmetric.critic.normalizer.mean.shape[0] == actor_size


def test_only_the_sparse_reward_reaches_the_buffer(tmp_path: Path) -> None:
    trainer = _trainer(tmp_path, None, exploration_noise_min=1.0, exploration_noise_max=1.0)
    for _ in range(60):
        trainer.explore()
    rewards = {round(r, 3) for r in trainer.buffer.data["reward"][: trainer.buffer.size].unique().tolist()}
    assert rewards <= {0.0, -1.0, -200.0}  # -2 / (1 - gamma) on a crash


def test_gamma_must_match_the_task(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"td3\.gamma=0\.97 must equal the task's gamma=0\.99"):
        _trainer(tmp_path, None, gamma=0.97)


def test_checkpoint_resumes_where_training_stopped(tmp_path: Path, expert: Path) -> None:
    trainer = _trainer(tmp_path, expert)
    trainer.train(20, progress=False)
    first = trainer.agent.actor.net[0].weight.clone()
    resumed = _trainer(tmp_path, expert)
    resumed.load(tmp_path / "run" / "checkpoint.pt")
    assert resumed.env_steps == 20 and resumed.buffer.size == trainer.buffer.size
    torch.testing.assert_close(resumed.agent.actor.net[0].weight, first)
    resumed.train(30, progress=False)
    lines = (tmp_path / "run" / "metrics.jsonl").read_text().splitlines()
    assert [json.loads(line)["env_steps"] for line in lines] == [10, 20, 30]
    record = json.loads(lines[-1])
    for key in ("success_rate", "q_mean", "expert_fraction", "env_steps_per_s", "gradient_steps_per_s"):
        assert key in record
    assert record["explore_ms"] > 0 and record["updates_ms"] > 0 and record["evaluation_s"] > 0  # where time went


def test_a_run_still_mixing_expert_data_will_not_resume_without_its_dataset(tmp_path: Path, expert: Path) -> None:
    trainer = _trainer(tmp_path, expert)
    trainer.train(10, progress=False)
    assert trainer.mixing
    with pytest.raises(ValueError, match="resume it with its --dataset"):
        _trainer(tmp_path, None).load(tmp_path / "run" / "checkpoint.pt")


def test_expert_data_of_another_observation_width_is_refused_naming_both_widths(tmp_path: Path, expert: Path) -> None:
    data = load_replay(expert)
    narrower = {**data, "actor_obs": data["actor_obs"][:, :-1]}  # as a dataset of another task config
    width = data["actor_obs"].shape[1]
    with pytest.raises(DatasetError, match=rf"expert dataset's actor observations have {width - 1} values where "):
        Trainer(make_task("toy_push"), TD3Config(**SMALL), tmp_path / "run", expert=narrower, device="cpu")


def test_best_pt_keeps_the_highest_success_then_the_fastest_policy_across_a_resume(tmp_path: Path) -> None:
    trainer = _trainer(tmp_path, None)
    best = tmp_path / "run" / "best.pt"
    best.parent.mkdir()

    def offer(step: int, success: float, time_s: float | None) -> int:
        trainer.env_steps = step
        trainer._keep_if_best({"success_rate": success, "completion_time_mean_s": time_s})
        return torch.load(best, weights_only=False)["env_steps"]

    assert offer(10, 0.0, None) == 10
    assert offer(20, 0.5, 4.0) == 20
    assert offer(30, 0.5, 4.5) == 20  # as successful, slower: kept out
    assert offer(40, 0.5, 3.0) == 40
    assert offer(50, 0.25, 1.0) == 40  # faster but less successful: kept out
    trainer.save(tmp_path / "run" / "checkpoint.pt")
    resumed = _trainer(tmp_path, None)
    resumed.load(tmp_path / "run" / "checkpoint.pt")
    trainer = resumed
    assert offer(60, 0.5, 3.5) == 40 and offer(70, 1.0, 5.0) == 70
    assert torch.load(best, weights_only=False)["buffer"] is None


def test_a_wall_clock_limit_stops_training_checkpointed_and_a_resume_refills_the_buffer(
    tmp_path: Path, expert: Path
) -> None:
    trainer = _trainer(tmp_path, expert, checkpoint_buffer=False, checkpoint_interval=1000)
    # A few steps first: the limit covers set-up too, which on a loaded machine can use all
    # of it before the first step, and the test is about stopping a run under way.
    trainer.train(3, progress=False)
    trainer.train(10_000, progress=False, max_wall_s=0.5)
    assert trainer.stopped_early and 3 <= trainer.env_steps < 10_000
    saved = torch.load(tmp_path / "run" / "checkpoint.pt", weights_only=False)
    assert saved["buffer"] is None and saved["env_steps"] == trainer.env_steps
    resumed = _trainer(tmp_path, expert, checkpoint_buffer=False, checkpoint_interval=1000)
    resumed.load(tmp_path / "run" / "checkpoint.pt")
    assert resumed.buffer.size == 0 and resumed.env_steps == trainer.env_steps
    updates = resumed.agent.updates
    resumed.train(trainer.env_steps + 5, progress=False)
    assert not resumed.stopped_early and resumed.env_steps == trainer.env_steps + 5
    # Learning waits until the empty buffer holds learning_starts steps again: 2 of the 5.
    assert resumed.agent.updates - updates == 4
    assert resumed.buffer.size == 5 * SMALL["num_envs"]


def test_a_resume_without_the_buffer_paces_its_updates_with_the_refill(tmp_path: Path, expert: Path) -> None:
    # Saved at step 20: the buffer then held 160 transitions, so 20 steps refill it.
    paced = {"checkpoint_buffer": False, "checkpoint_interval": 1000, "gradient_steps": 4, "learning_starts": 0}
    trainer = _trainer(tmp_path, expert, **paced)
    trainer.train(20, progress=False)
    saved = tmp_path / "step20.pt"  # apart from the run folder, where every resume saves its own
    trainer.save(saved)
    counts = {}
    for refill_paced_updates in (True, False):
        resumed = _trainer(tmp_path, expert, **paced, refill_paced_updates=refill_paced_updates)
        resumed.load(saved)
        per_step = []
        for step in range(21, 31):
            before = resumed.agent.updates
            resumed.train(step, progress=False)
            per_step.append(resumed.agent.updates - before)
        counts[refill_paced_updates] = per_step
    # Share refilled after step k: k/20, so 4k/20 updates a step, at least one, the
    # fractions carried over: 1 a step up to a quarter refilled, then 1.2, 1.4, ... 2.0.
    assert counts[True][:5] == [1] * 5 and max(counts[True]) == 2
    assert sum(counts[True]) in (12, 13)  # 13 gradient steps due, give or take float rounding
    assert counts[False] == [4] * 10
    with_buffer = _trainer(tmp_path, expert, **{**paced, "checkpoint_buffer": True})
    with_buffer.train(20, progress=False)
    with_buffer.save(saved)
    resumed = _trainer(tmp_path, expert, **paced)
    resumed.load(saved)  # its buffer came back: nothing to pace
    resumed.train(21, progress=False)
    assert resumed.agent.updates - with_buffer.agent.updates == 4
    trainer.save(saved)
    resumed = _trainer(tmp_path, expert, **paced)
    resumed.load(saved)
    resumed.train(40, progress=False)
    before = resumed.agent.updates
    resumed.train(41, progress=False)  # refilled: the full rate again
    assert resumed.agent.updates - before == 4 and resumed.refill_rows is None


def test_train_and_eval_commands_run_on_the_toy_task(
    tmp_path: Path, expert: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    preset = Preset(name="toy_cli", task="toy_push", training=SMALL)
    path = save_preset(preset, tmp_path)
    run = tmp_path / "run"
    train = [sys.executable, "-m", "workbench.cli", "train", "--preset", str(path), "--dataset", str(expert),
             "--steps", "20", "--out", str(run)]  # fmt: skip
    result = subprocess.run(train, capture_output=True, text=True, timeout=300, check=False)
    assert result.returncode == 0, result.stderr
    assert (run / "checkpoint.pt").exists() and (run / "metrics.jsonl").exists()
    if importlib.util.find_spec("tensorboard") is not None:  # the optional extra
        assert list(run.glob("events.out.tfevents.*"))  # TensorBoard's curves beside the record
    assert "smpc2rl: step 10: success " in result.stderr and "smpc2rl: step 20: success " in result.stderr
    quiet = [sys.executable, "-m", "workbench.cli", "--quiet", *train[3:-4], "--steps", "30", "--out", str(run)]
    result = subprocess.run(quiet, capture_output=True, text=True, timeout=300, check=False)
    assert result.returncode == 0, result.stderr
    assert "step 30: success" not in result.stderr  # --quiet: warnings only; the record still has it
    assert json.loads((run / "metrics.jsonl").read_text().splitlines()[-1])["env_steps"] == 30
    evaluation = subprocess.run(
        [sys.executable, "-m", "workbench.cli", "eval", "--checkpoint", str(run / "checkpoint.pt"), "--episodes", "4",
         "--episodes-out", str(tmp_path / "episodes.jsonl")],
        capture_output=True, text=True, timeout=300, check=False,
    )  # fmt: skip
    assert evaluation.returncode == 0, evaluation.stderr
    report = json.loads(evaluation.stdout[evaluation.stdout.index("{") :])
    assert report["teacher_success_rate"] is not None and 0.0 <= report["policy_success_rate"] <= 1.0
    episodes = [json.loads(line) for line in (tmp_path / "episodes.jsonl").read_text().splitlines()]
    assert len(episodes) == 4 and sum(e["success"] for e in episodes) / 4 == report["policy_success_rate"]
    assert report["slow_tail"]["tail"]["episodes"] + report["slow_tail"]["rest"]["episodes"] == 4
    assert report["ranges"] == "trained"

    wider = subprocess.run(
        [sys.executable, "-m", "workbench.cli", "eval", "--checkpoint", str(run / "checkpoint.pt"), "--episodes", "3",
         "--widen-ranges", "1.5", "--teacher-preset", str(path), "--teacher-tiles", "2"],
        capture_output=True, text=True, timeout=300, check=False,
    )  # fmt: skip
    assert wider.returncode == 0, wider.stderr
    report = json.loads(wider.stdout[wider.stdout.index("{") :])
    assert report["ranges"] == "overridden" and report["teacher_preset"] == "toy_cli"
    teacher = report["teacher_on_same_episodes"]
    assert teacher["episodes"] == 3 and len(teacher["episode_times_s"]) == 3 and teacher["seed"] == 100
    assert 0 <= report["paired"]["episodes_both_solved"] <= 3
    _reuses_a_stored_teacher_only_on_the_same_episodes(tmp_path, run / "checkpoint.pt", wider.stdout, capsys)


def _reuses_a_stored_teacher_only_on_the_same_episodes(
    tmp_path: Path, checkpoint: Path, stdout: str, capsys: pytest.CaptureFixture[str]
) -> None:
    from workbench.cli.main import main

    stored = tmp_path / "wider.json"
    stored.write_text(stdout[stdout.index("{") :])
    teacher = json.loads(stored.read_text())["teacher_on_same_episodes"]
    common = ["eval", "--checkpoint", str(checkpoint), "--teacher-result", str(stored)]
    capsys.readouterr()
    assert main([*common, "--episodes", "2", "--widen-ranges", "1.5"]) == 0
    reused = json.loads(capsys.readouterr().out)
    assert reused["teacher_on_same_episodes"]["episode_times_s"] == teacher["episode_times_s"][:2]  # a prefix
    assert reused["teacher_on_same_episodes"]["taken_from"] == str(stored) and reused["teacher_preset"] == "toy_cli"
    assert reused["paired"] == paired(reused["policy_episode_times_s"], teacher["episode_times_s"][:2])
    older = json.loads(stored.read_text())  # written before a field with a neutral default existed
    del older["task_config"]["deployment"]
    (tmp_path / "older.json").write_text(json.dumps(older))
    older_flags = ["eval", "--checkpoint", str(checkpoint), "--teacher-result", str(tmp_path / "older.json")]
    assert main([*older_flags, "--episodes", "2", "--widen-ranges", "1.5"]) == 0
    assert (
        json.loads(capsys.readouterr().out)["teacher_on_same_episodes"]["episode_times_s"]
        == reused["teacher_on_same_episodes"]["episode_times_s"]
    )
    refusals = {
        "its seed is 100, this evaluation's is 101": ["--episodes", "2", "--widen-ranges", "1.5", "--seed", "101"],
        "its task_config.": ["--episodes", "2"],  # the trained ranges: other episodes
        "3 episodes, this evaluation runs 4": ["--episodes", "4", "--widen-ranges", "1.5"],
    }
    for reason, flags in refusals.items():
        assert main([*common, *flags]) == 2
        assert reason in capsys.readouterr().err
    (tmp_path / "policy_only.json").write_text("{}")
    assert main(["eval", "--checkpoint", str(checkpoint), "--teacher-result", str(tmp_path / "policy_only.json")]) == 2
    assert "no teacher_on_same_episodes" in capsys.readouterr().err


def test_n_step_returns_stop_at_episode_ends() -> None:
    from rl.nstep import NStepWindow, nstep_dataset

    gamma = 0.5
    # two episodes: 3 steps ending in success, then 2 steps truncated
    data = {
        "episode_id": torch.tensor([0, 0, 0, 1, 1]),
        "step": torch.tensor([0, 1, 2, 0, 1]),
        "reward": torch.tensor([-1.0, -1.0, 0.0, -1.0, -1.0]),
        "terminated": torch.tensor([False, False, True, False, False]),
        "truncated": torch.tensor([False, False, False, False, True]),
        "actor_obs": torch.arange(5.0)[:, None], "critic_obs": torch.arange(5.0)[:, None],
        "next_actor_obs": torch.arange(1.0, 6.0)[:, None], "next_critic_obs": torch.arange(1.0, 6.0)[:, None],
        "action": torch.zeros(5, 1),
    }  # fmt: skip
    out = nstep_dataset(data, n=3, gamma=gamma, with_return_to_go=True)
    torch.testing.assert_close(out["reward"], torch.tensor([-1.5, -1.0, 0.0, -1.5, -1.0]))
    torch.testing.assert_close(out["terminated"], torch.tensor([1.0, 1.0, 1.0, 0.0, 0.0]))
    torch.testing.assert_close(out["discount"], torch.tensor([0.125, 0.25, 0.5, 0.25, 0.5]))
    torch.testing.assert_close(out["next_critic_obs"][:, 0], torch.tensor([3.0, 3.0, 3.0, 5.0, 5.0]))
    # the realised return to the episode's end; unknown (-inf) where the episode was cut short
    minus_inf = float("-inf")
    torch.testing.assert_close(out["return_to_go"], torch.tensor([-1.5, -1.0, 0.0, minus_inf, minus_inf]))
    shuffled = nstep_dataset(
        {name: value[[4, 2, 0, 3, 1]] for name, value in data.items()}, n=1, gamma=gamma, with_return_to_go=True
    )
    torch.testing.assert_close(shuffled["actor_obs"][:, 0], torch.arange(5.0))  # sorted back, returns with it
    torch.testing.assert_close(shuffled["return_to_go"], out["return_to_go"])
    window = NStepWindow(n=2, gamma=gamma)
    steps = [dict(zip(("reward", "ended", "terminated"), values, strict=True)) for values in
             ((-1.0, 0.0, 0.0), (0.0, 1.0, 1.0), (-1.0, 0.0, 0.0))]  # fmt: skip
    emitted = []
    for i, step in enumerate(steps):
        tensors = {k: torch.tensor([v]) for k, v in step.items()}
        tensors |= {name: torch.tensor([[float(i)]]) for name in ("actor_obs", "critic_obs", "action")}
        tensors |= {name: torch.tensor([[float(i + 1)]]) for name in ("next_actor_obs", "next_critic_obs")}
        emitted.append(window.push(tensors))
    assert emitted[0] is None
    assert float(emitted[1]["reward"]) == -1.0 and float(emitted[1]["terminated"]) == 1.0
    assert float(emitted[2]["reward"]) == 0.0 and float(emitted[2]["discount"]) == 0.5  # the success step alone


def test_target_networks_move_tau_of_the_way_and_copy_the_normalisers(tmp_path: Path) -> None:
    agent = _trainer(tmp_path, None, tau=0.25).agent
    with torch.no_grad():
        for parameter in [*agent.actor.parameters(), *agent.critic.parameters()]:
            parameter.add_(1.0)
    agent.critic.normalizer.update(torch.randn(32, agent.critic.normalizer.mean.shape[0]) + 3.0)
    before = [p.clone() for p in [*agent.actor_target.parameters(), *agent.critic_target.parameters()]]
    agent._polyak()
    online = [*agent.actor.parameters(), *agent.critic.parameters()]
    after = [*agent.actor_target.parameters(), *agent.critic_target.parameters()]
    for old, new, source in zip(before, after, online, strict=True):
        torch.testing.assert_close(new, old + 0.25 * (source - old))
    torch.testing.assert_close(agent.critic_target.normalizer.mean, agent.critic.normalizer.mean)


@pytest.mark.parametrize("precision", ["tf32", "bf16"])
def test_learner_precision_keeps_updates_finite_and_inside_the_bound(tmp_path: Path, precision: str) -> None:
    """tf32 has no CPU kernels, so on the CPU it must be exactly fp32; bf16 autocast runs on
    both and must keep the critic's output (computed in fp32) inside its bound."""
    runs = {}
    for name in ("fp32", precision):
        torch.manual_seed(0)
        trainer = _trainer(tmp_path / name, None, precision=name, batch_size=256)
        for _ in range(20):
            trainer.explore()
        agent = trainer.agent
        agent.precision = name  # autocast itself, also on a CPU where a run would fall back to fp32
        metrics = [agent.update(trainer.mixing) for _ in range(10)][-1]
        assert all(torch.isfinite(value).all() for value in metrics.values())
        assert float(metrics["q_min"]) >= -2.0 - 1e-6 and float(metrics["q_max"]) <= 0.0
        runs[name] = [p.detach().clone() for p in agent.critic.parameters()]
    if precision == "tf32":
        for exact, other in zip(runs["fp32"], runs["tf32"], strict=True):
            torch.testing.assert_close(other, exact, rtol=0, atol=0)
    else:
        assert any(not torch.equal(a, b) for a, b in zip(runs["fp32"], runs["bf16"], strict=True))
    with pytest.raises(ValidationError, match="precision"):
        TD3Config(precision="fp16")


@pytest.mark.parametrize("native", [True, False])
def test_bf16_updates_run_as_fp32_with_a_warning_only_without_native_bf16(
    tmp_path: Path, caplog: pytest.LogCaptureFixture, monkeypatch: pytest.MonkeyPatch, native: bool
) -> None:
    monkeypatch.setattr(precision_module, "native_bf16", lambda device: native)
    ran_under = []
    real = agent_module.learner_precision

    def recording(precision, device, cache=True):
        ran_under.append(precision)
        return real(precision, device, cache)

    monkeypatch.setattr(agent_module, "learner_precision", recording)
    with caplog.at_level(logging.WARNING, logger="rl.trainer"):
        trainer = _trainer(tmp_path, None, precision="bf16", batch_size=64)
    for _ in range(3):
        trainer.explore()
    trainer.agent.update(trainer.mixing)
    expected = "bf16" if native else "fp32"
    assert ran_under == [expected]
    warnings = [r.getMessage() for r in caplog.records if r.name == "rl.trainer"]
    if native:
        assert not warnings
    else:
        assert any("no native bf16 matrix instructions; the learner runs in fp32" in w for w in warnings)
    assert trainer._evaluate_and_log(0.0, 0, 0)["precision"] == expected  # metrics.jsonl says what ran


def test_tf32_is_fp32_where_there_are_no_tf32_tensor_cores() -> None:
    assert effective_precision("tf32", torch.device("cpu")) == "fp32"
    assert effective_precision("fp32", torch.device("cpu")) == "fp32"


def _ending_transitions(agent: TD3Agent, n: int, reward: float) -> dict[str, torch.Tensor]:
    """n random transitions that all end their episode with `reward`: no bootstrap, so the
    critic's target is exactly reward x reward_scale."""
    data = agent.replay.online.data
    batch = {name: torch.randn((n, *tensor.shape[1:]), device=tensor.device) for name, tensor in data.items()}
    batch["action"] = batch["action"].clamp(-1.0, 1.0)
    batch["reward"] = torch.full((n,), reward, device=agent.device)
    batch["terminated"] = torch.ones(n, device=agent.device)
    batch["discount"] = torch.full((n,), agent.config.gamma, device=agent.device)
    return batch


ON_CUDA = pytest.mark.skipif(not torch.cuda.is_available(), reason="CUDA graphs need a GPU")


@pytest.mark.parametrize("device,graph", [("cpu", False), pytest.param("cuda", True, marks=ON_CUDA)])
def test_updates_learn_from_what_the_buffer_holds_now(tmp_path: Path, device: str, graph: bool) -> None:
    """A captured update must read the buffer's current contents and count, not those it
    was recorded with: half the transitions added after the first updates pay -100, so Q
    must move from -0.01 to about their mean, then to -1 once all of them pay -100. The
    eager CPU run is the same test's control."""
    config = TD3Config(**{**SMALL, "batch_size": 256, "critic_lr": 1e-3, "cuda_graph": graph})
    trainer = Trainer(make_task("toy_push"), config, tmp_path / "run", device=device)
    agent = trainer.agent
    assert (agent.captured is not None) == graph

    def q_after(updates: int) -> float:
        values = [float(agent.update(trainer.mixing)["q_mean"]) for _ in range(updates)]
        return sum(values[-50:]) / 50

    trainer.buffer.add(_ending_transitions(agent, 512, -1.0))
    assert q_after(400) == pytest.approx(-0.01, abs=0.01)
    trainer.buffer.add(_ending_transitions(agent, 512, -100.0))
    assert -0.7 < q_after(600) < -0.3
    trainer.buffer.data["reward"].fill_(-100.0)
    assert q_after(600) < -0.85
    if graph:
        assert len(agent.captured.graphs) == 2  # (no mixing) x (critic only, with actor)


class _Straight(torch.nn.Module):
    """Drives the toy pusher straight along x: back (-1, away from puck and goal, out of the
    arena) or forward (+1, into the puck, which reaches the goals that lie ahead)."""

    def __init__(self, direction: float = -1.0) -> None:
        super().__init__()
        self.direction = direction
        self.unused = torch.nn.Parameter(torch.zeros(1))  # evaluate() reads the device off it

    def forward(self, observation: torch.Tensor) -> torch.Tensor:
        return torch.tensor([self.direction, 0.0]).expand(observation.shape[0], 2)


def test_evaluation_and_exploration_count_crashes(tmp_path: Path) -> None:
    small_arena = {"arena_half_size_m": 0.25}
    env = Env(make_task("toy_push", small_arena), nworld=4, seed=0)
    result = evaluate(env, _Straight(-1.0), episodes=6)
    assert result.crash_rate == 1.0 and result.success_rate == 0.0
    trainer = Trainer(make_task("toy_push", small_arena), TD3Config(**SMALL), tmp_path / "run", device="cpu")
    trainer.train(200, progress=False)
    rows = [json.loads(line) for line in (tmp_path / "run" / "metrics.jsonl").read_text().splitlines()]
    assert sum(row["explore_episodes"] for row in rows) > 0
    for row in rows:
        if row["explore_episodes"]:
            shares = row["explore_success_share"] + row["explore_crash_share"] + row["explore_timeout_share"]
            assert shares == pytest.approx(1.0)
    assert max(row["explore_crash_share"] for row in rows) > 0  # noisy actions leave a 0.25 m arena


def test_episode_log_keeps_each_episodes_outcome_approach_and_contacts() -> None:
    env = Env(make_task("toy_push"), nworld=8, seed=3)
    log = EpisodeLog()
    result = evaluate(env, _Straight(1.0), episodes=12, log=log)
    records = log.records
    assert len(records) == 12 and 0.0 < result.success_rate < 1.0  # some goals lie ahead, some do not
    assert sum(r.success for r in records) / 12 == result.success_rate
    assert sorted(r.time_s for r in records if r.success) == pytest.approx(sorted(result.completion_times_s))
    for record in records:
        assert sum(record.contact_share.values()) == pytest.approx(1.0)
        assert record.min_distance_m <= min(record.start_distance_m, record.end_distance_m) + 1e-6
        assert record.contact_share["none"] < 1.0 and record.object_last_moved_s is not None  # pushed
        if record.success:
            assert record.min_distance_at_s == pytest.approx(record.time_s)
    tail = slow_tail(records)
    assert tail["tail"]["episodes"] + tail["rest"]["episodes"] == 12
    assert tail["tail"]["failed"] == sum(not r.success for r in records)

    backwards = EpisodeLog()
    evaluate(Env(make_task("toy_push"), nworld=4, seed=3), _Straight(-1.0), episodes=4, log=backwards)
    for record in backwards.records:  # at most grazed at the start: the puck stays where it was
        assert record.contact_share["none"] > 0.9 and record.object_last_moved_s is None
        assert record.end_distance_m == pytest.approx(record.start_distance_m, abs=0.005)


def test_clipped_double_q_bootstraps_from_the_twin_minimum_and_off_from_their_mean(tmp_path: Path) -> None:
    n = 16
    targets = {}
    for clipped in (True, False):
        torch.manual_seed(3)  # the same networks, so the twin targets differ only by the switch
        agent = _trainer(tmp_path / str(clipped), None, smoothing_noise=0.0, clipped_double_q=clipped).agent
        actor_size = agent.actor.normalizer.mean.shape[0]
        critic_size = agent.critic.normalizer.mean.shape[0]
        batch = {
            "actor_obs": torch.zeros(n, actor_size), "critic_obs": torch.zeros(n, critic_size),
            "action": torch.zeros(n, 2), "next_actor_obs": torch.randn(n, actor_size),
            "next_critic_obs": torch.randn(n, critic_size) * 3, "reward": torch.zeros(n),
            "terminated": torch.zeros(n), "discount": torch.ones(n),
        }  # fmt: skip
        with torch.no_grad():
            next_action = agent.actor_target(batch["next_actor_obs"])
            q1, q2 = agent.critic_target(batch["next_critic_obs"], next_action)
        targets[clipped] = agent.td_target(batch)
        expected = torch.minimum(q1, q2) if clipped else 0.5 * (q1 + q2)
        torch.testing.assert_close(targets[clipped], expected)
    assert bool((q1 != q2).any())  # the twins disagree, so the two targets are not the same number
    assert bool((targets[False] > targets[True]).any()) and bool((targets[False] >= targets[True] - 1e-7).all())


def test_expert_return_floor_holds_expert_targets_at_their_realised_return(tmp_path: Path, expert: Path) -> None:
    trainer = _trainer(tmp_path, expert, batch_size=100, expert_return_floor=True)
    agent = trainer.agent
    for _ in range(3):
        trainer.explore()
    floor = trainer.expert.data["return_to_go"][: trainer.expert.size]
    assert bool(torch.isfinite(floor).all()) and float(floor.max()) <= 0.0  # every toy episode succeeded
    with torch.no_grad():  # a critic that values everything at the crash bound
        for layer in (agent.critic_target.q1[-1], agent.critic_target.q2[-1]):
            layer.weight.zero_()
            layer.bias.fill_(-50.0)
    batch = trainer.replay.sample(trainer.mixing, agent.generator)
    target = agent.td_target(batch)
    expert_rows = torch.isfinite(batch["return_to_go"])
    assert int(expert_rows.sum()) == 50  # half the batch is expert data, the online half has no floor
    torch.testing.assert_close(target[expert_rows], torch.maximum(
        0.01 * batch["reward"][expert_rows] + batch["discount"][expert_rows]
        * (1 - batch["terminated"][expert_rows]) * -2.0, 0.01 * batch["return_to_go"][expert_rows]))  # fmt: skip
    assert bool((target[expert_rows] > -1.0).all())  # the teacher's actions are valued as it realised them
    online_bootstraps = batch["terminated"][~expert_rows] == 0
    assert bool((target[~expert_rows][online_bootstraps] < -1.9).all())  # no floor: the critic's -2 passes
    plain = _trainer(tmp_path / "plain", expert, batch_size=100)
    plain.explore()
    plain_batch = plain.replay.sample(plain.mixing, plain.agent.generator)
    assert "return_to_go" not in plain_batch  # off by default: the paper's target


def test_random_episode_start_spreads_the_time_limits_over_steps(tmp_path: Path) -> None:
    trainer = _trainer(tmp_path, None, random_episode_start=True, num_envs=64)
    max_steps = trainer.env.task.config.max_steps
    elapsed = trainer.env.steps.clone()
    assert int(elapsed.min()) >= 0 and int(elapsed.max()) < max_steps
    assert len(torch.unique(elapsed)) > 32  # not one synchronized phase
    trainer.explore()
    truncated_at_once = int((trainer.env.steps == 0).sum())  # worlds whose limit came this step
    assert truncated_at_once < 8
    synchronized = _trainer(tmp_path / "b", None, num_envs=64)
    assert int(synchronized.env.steps.max()) == 0  # the default: every world starts at step 0


def test_updates_on_a_cpu_use_the_threads_asked_for_and_give_them_back() -> None:
    from rl.trainer import update_threads

    before = torch.get_num_threads()
    with update_threads("cpu", before + 1):
        assert torch.get_num_threads() == before + 1
    assert torch.get_num_threads() == before
    with update_threads("cuda", before + 1):  # a GPU learner leaves torch's CPU threads alone
        assert torch.get_num_threads() == before
    assert TD3Config().cpu_update_threads == 1  # more only when asked: busy cores make it far slower
