"""A preset run's report: `report.json`, and `report.md` with PNG plots a reviewer can judge.

Plots: success rate and expert fraction over training, completion-time histograms of
teacher and policy, and the contact-mode mix of the teacher's episodes and its dataset.
matplotlib draws them off-screen.
"""

from __future__ import annotations

import io
import json
from collections.abc import Iterator
from contextlib import contextmanager
from datetime import UTC, datetime
from pathlib import Path

from tasks.files import write_atomic, write_bytes_atomic
from tasks.records import read_records
from workbench.pipeline.budgets import BUDGETS
from workbench.presets import load_preset, shipped_presets_folder


def write_report(out: Path, report: dict, metrics: Path) -> None:
    """`report` as it is, plus the command that makes it again and the day it was made, so
    a number quoted from the report can be traced to both."""
    report = {**report, "command": reproducing_command(report), "date": datetime.now(UTC).strftime("%Y-%m-%d")}
    write_atomic(out / "report.json", json.dumps(report, indent=1) + "\n")
    plots = out / "plots"
    plots.mkdir(exist_ok=True)
    records = read_records(metrics)
    _training_plot(records, plots / "training.png")
    _times_plot(report, plots / "completion_times.png")
    _modes_plot(report, plots / "contact_modes.png")
    write_atomic(out / "report.md", _markdown(report))


def reproducing_command(report: dict) -> str:
    """The `run-preset` call that makes this report: the shipped preset by name, any other
    by the copy the run folder keeps (`preset.json`), with every flag that changed the
    budget or the training's wall clock."""
    shipped = shipped_presets_folder() / f"{report['preset']}.json"
    same = shipped.is_file() and load_preset(shipped).content_hash == report["preset_hash"]
    parts = ["smpc2rl run-preset", report["preset"] if same else "<run folder>/preset.json"]
    parts.append(f"--budget {report['budget']}")
    if report["backend"] != "mujoco":
        parts.append(f"--backend {report['backend']}")
    budget, settings = BUDGETS[report["budget"]], report["budget_settings"]
    if settings["samples"] != budget.samples:
        parts.append(f"--dataset-samples {settings['samples']}")
    if settings["train_steps"] != budget.train_steps:
        parts.append(f"--train-steps {settings['train_steps']}")
    if report.get("train_wall_s") is not None:
        parts.append(f"--train-wall-s {report['train_wall_s']:g}")
    return " ".join(parts)


@contextmanager
def _figure(path: Path, title: str, height: float = 3.2) -> Iterator[object]:
    """An off-screen axis to draw on; laid out, saved to `path` and closed on exit."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axis = plt.subplots(figsize=(6, height), dpi=110)
    try:
        yield axis
        axis.set_title(title)
        figure.tight_layout()
        image = io.BytesIO()
        figure.savefig(image, format="png")
        write_bytes_atomic(path, image.getvalue())
    finally:
        plt.close(figure)


def _training_plot(records: list[dict], path: Path) -> None:
    with _figure(path, "training: success rate and expert data mixed in") as axis:
        steps = [r["env_steps"] for r in records]
        axis.plot(steps, [r["success_rate"] for r in records], "o-", color="tab:green", label="policy success")
        axis.plot(steps, [r["expert_fraction"] for r in records], "s--", color="tab:orange", label="expert fraction")
        axis.set_xlabel("env steps (per env)")
        axis.set_ylim(-0.02, 1.02)
        axis.grid(alpha=0.3)
        axis.legend(loc="center right")


def _times_plot(report: dict, path: Path) -> None:
    with _figure(path, "completion times") as axis:
        teacher = report["teacher"].get("completion_times_s") or []
        policy = report["policy"].get("policy_completion_times_s") or []
        values = teacher + policy
        if values:
            bins = max(5, min(30, len(set(values))))
            low, high = min(values), max(values)
            edges = [low + (high - low) * i / bins for i in range(bins + 1)] if high > low else bins
            axis.hist(teacher, bins=edges, alpha=0.6, color="tab:blue", label=f"SMPC teacher ({len(teacher)})")
            axis.hist(policy, bins=edges, alpha=0.6, color="tab:green", label=f"policy ({len(policy)})")
            axis.legend()
        axis.set_xlabel("task completion time (s), successful episodes")
        axis.set_ylabel("episodes")


def _modes_plot(report: dict, path: Path) -> None:
    with _figure(path, "contact-mode mix", height=3.0) as axis:
        teacher = report["teacher"].get("contact_mode_shares") or {}
        dataset = report["dataset"].get("contact_mode_shares") or {}
        modes = [m for m in ("arm", "legs", "body", "mixed") if teacher.get(m) or dataset.get(m)] or ["arm"]
        width = 0.38
        positions = range(len(modes))
        for side, shares, label in ((-1, teacher, "teacher episodes"), (1, dataset, "dataset")):
            offsets = [p + side * width / 2 for p in positions]
            axis.bar(offsets, [shares.get(m, 0.0) for m in modes], width, label=label)
        axis.set_xticks(list(positions), modes)
        axis.set_ylim(0, 1.05)
        axis.set_ylabel("share of contact steps")
        axis.legend()


def _verdict(report: dict) -> str:
    """A run whose preset sets no thresholds has nothing to pass: say so rather than "passed"."""
    if not report["thresholds"]:
        return "no thresholds set"
    return "passed" if report["passed"] else "FAILED"


def _markdown(report: dict) -> str:
    teacher, policy, check = report["teacher"], report["policy"], report["sim2sim"]
    training = report.get("training") or {}
    steps, target = training.get("env_steps"), training.get("target_env_steps")
    chosen = f"`{policy['checkpoint']}` (step {policy['checkpoint_env_steps']})"
    if policy["checkpoint"] == "best.pt":
        choice = "The policy is the best the training's own evaluations saw, measured again here on other seeds."
    else:
        choice = "The policy is the last checkpoint (the run predates best.pt)."
    progress = "complete" if training.get("complete", True) else "**incomplete** (stopped by its wall-clock limit)"
    rows = "\n".join(
        f"| {v['name']} | {v['required']} | {_number(v['measured'])} | {'pass' if v['passed'] else '**FAIL**'} |"
        for v in report["thresholds"]
    )
    return f"""# Preset run: {report["preset"]}

Task `{report["task"]}`, preset hash `{report["preset_hash"]}`, budget `{report["budget"]}`,
backend `{report["backend"]}`. Verdict: **{_verdict(report)}**.
Made on {report["date"]} by `{report["command"]}`.

| | success | completion time (s) |
|---|---|---|
| SMPC teacher ({teacher["episodes"]} episodes) | {teacher["success_rate"]:.0%} | {_time(teacher, "")} |
| policy {chosen} ({policy["episodes"]} episodes) | {policy["policy_success_rate"]:.0%} | {_time(policy, "policy_")} |
| policy, sim-to-sim ({check["episodes"]} episodes) | {check["success_rate"]:.0%} | {_time(check, "")} |

Thresholds (from the preset):

| threshold | required | measured | |
|---|---|---|---|
{rows or "| (none) | | | |"}

![training](plots/training.png)

![completion times](plots/completion_times.png)

![contact modes](plots/contact_modes.png)

Training: {steps} of {target} env steps, {progress}; its last call ran
{_number(training.get("last_call_wall_s"))} s at {_number(training.get("last_call_env_steps_per_s"))} env steps/s
(transitions) and {_number(training.get("last_call_gradient_steps_per_s"))} gradient steps/s.
{choice}
Sim-to-sim: {check["engine"]}, disturbances {check["disturbances"]}, safety stops {check["safety_stops"]}.
Dataset: {report["dataset"].get("finished_episodes", "?")} teacher episodes.
{_slow_tail(policy.get("slow_tail"))}"""


def _slow_tail(tail: dict | None) -> str:
    """Where the policy's time goes: its failed and slow episodes against the rest."""
    if not tail:
        return ""
    rows = "\n".join(
        f"| {name} | {group['episodes']} ({group['failed']}) | {_number(group['median_time_s'])} "
        f"| {_number(group['median_most_of_the_way_at_s'])} | {_number(group['median_min_distance_m'])} |"
        for name, group in (("failed or slower than " + _number(tail["slower_than_s"]) + " s", tail["tail"]),
                            ("the rest", tail["rest"]))
    )  # fmt: skip
    return f"""
Policy episodes (`eval_episodes.jsonl`): the slow tail against the rest.

| episodes | count (failed) | median time (s) | median "most of the way" at (s) | median closest approach (m) |
|---|---|---|---|---|
{rows}
"""


def _number(value: float | None) -> str:
    return "n/a" if value is None else f"{value:.3g}"


def _time(numbers: dict, prefix: str) -> str:
    mean, std = numbers.get(f"{prefix}completion_time_mean_s"), numbers.get(f"{prefix}completion_time_std_s")
    return "n/a" if mean is None else f"{mean:.2f} ± {std or 0.0:.2f}"
