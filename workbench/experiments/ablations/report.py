"""A figure's results as the paper shows them: results.jsonl, a PNG and report.md.

`results.jsonl` holds one line per cell and seed (settings, dataset id, training curve,
final success, completion-time mean and std). The PNG is drawn like the paper's figure:
success over training with the mean over seeds and a band of one standard deviation
(every seed dotted where the paper does), bars of completion time for Q1, and the
datasets' teacher quality (Q3) or contact-mode mix (Q4) beside their curves.
`report.md` has the table and one computed verdict per paper claim
(`workbench.experiments.ablations.verdicts`).
"""

from __future__ import annotations

import io
import json
import statistics
import textwrap
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import itertools

import matplotlib.pyplot as plt

from tasks.files import read_document, write_atomic, write_bytes_atomic
from tasks.registry import TASKS
from workbench.experiments.ablations.figures import Figure
from workbench.experiments.ablations.verdicts import CellSummary, Verdict, fmt, verdicts
from workbench.presets import Preset

# Bulky per-episode lists stay in the cells' result.json files.
_LEFT_OUT = ("start_distances_m", "episode_success", "episode_time_s")


def summarize(figure: Figure, results: list[dict]) -> dict[str, CellSummary]:
    """Each cell over its seeds, in the figure's order."""
    by_cell: dict[str, list[dict]] = {}
    for result in results:
        by_cell.setdefault(result["cell"], []).append(result)
    summaries = {}
    for cell in figure.cells:
        runs = by_cell.get(cell.name, [])
        summaries[cell.name] = CellSummary(
            name=cell.name,
            label=cell.label,
            value=cell.value,
            seeds=len(runs),
            final=[r["final_success"] for r in runs],
            area=[statistics.fmean(p["success"] for p in r["curve"]) if r["curve"] else None for r in runs],
            max_drop=[_largest_fall(r["curve"]) for r in runs],
            time_mean=[r["completion_time_mean_s"] for r in runs],
            time_std=[r["completion_time_std_s"] for r in runs],
            teacher_time_mean=[_teacher(r)["completion_time_mean_s"] for r in runs],
            teacher_time_std=[_teacher(r)["completion_time_std_s"] for r in runs],
            teacher_success=[_teacher(r)["success_rate"] for r in runs],
            dataset_mode_shares=(runs[0]["dataset"] or {}).get("contact_mode_shares", {}) if runs else {},
            same_initial_states=[r["teacher"]["same_initial_states"] for r in runs if "teacher" in r],
            paired=[r["teacher"]["paired"] for r in runs if "teacher" in r],
        )
    return summaries


def _teacher(result: dict) -> dict:
    """The teacher a cell is compared with: the one run on its evaluation episodes (q1),
    else its dataset's collection record."""
    if "teacher" in result:
        return result["teacher"]
    dataset = result["dataset"] or {}
    return {
        "completion_time_mean_s": dataset.get("completion_time_mean_s"),
        "completion_time_std_s": dataset.get("completion_time_std_s"),
        "success_rate": dataset.get("teacher_success_rate"),
    }


def _largest_fall(curve: list[dict]) -> float | None:
    if len(curve) < 2:
        return None
    return max(0.0, *(a["success"] - b["success"] for a, b in itertools.pairwise(curve)))


def write_results(out: Path, results: list[dict]) -> None:
    lines = [json.dumps({k: v for k, v in r.items() if k not in _LEFT_OUT}) + "\n" for r in results]
    write_atomic(out / "results.jsonl", "".join(lines))


def write_report(
    out: Path, figure: Figure, preset: Preset, results: list[dict], command: str, wall_s: float
) -> list[Verdict]:
    """results.jsonl, `<figure>.png` and report.md; returns the verdicts."""
    write_results(out, results)
    cells = summarize(figure, results)
    mode = TASKS[preset.task].intended_mode
    found = verdicts(figure.name, cells, mode.name.lower() if mode is not None else None)
    _plot(out / f"{figure.name}.png", figure, preset, cells, results)
    write_atomic(out / "report.md", _markdown(out, figure, preset, cells, results, found, command, wall_s))
    return found


def _markdown(
    out: Path,
    figure: Figure,
    preset: Preset,
    cells: dict[str, CellSummary],
    results: list[dict],
    found: list[Verdict],
    command: str,
    wall_s: float,
) -> str:
    first = results[0]
    seeds = max(c.seeds for c in cells.values())
    cell_walls = sum(r.get("cell_wall_s", 0.0) for r in results)
    budget = json.loads(read_document(out / "grid.json"))["budget_settings"]
    lines = [
        f"# {figure.title}",
        "",
        f"Preset `{preset.name}` ({preset.content_hash}), task `{preset.task}`, {seeds} seed(s), "
        f"backend {first['backend']}, {first['settings']['train_steps']} environment steps per run "
        f"(x{first['settings']['num_envs']} environments), evaluated every {budget['eval_interval']} steps "
        f"over {budget['eval_episodes']} episodes; expert datasets collected with {budget['tiles']} "
        "tiles, seed 0, shared by every training seed.",
        "",
        f"Command: `{command}`",
        "",
        f"Wall time: the cells took {cell_walls:.0f} s in all (each cell's own time: its dataset's collection "
        "where it made it, its training where it trained it, and its evaluation; a cell whose dataset or run "
        "another cell of the store had made takes only its evaluation, plus, where cells ran side by side, "
        f"the wait for another cell still making it); the call that wrote this report: {wall_s:.0f} s.",
        "",
        f"| {figure.setting} | seeds | dataset | teacher success | teacher time (s) | final success | "
        "mean success over training | completion time (s) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    by_cell = {r["cell"]: r for r in results}
    for cell in cells.values():
        result = by_cell.get(cell.name, {})
        lines.append(
            f"| {cell.label} | {cell.seeds} | {result.get('dataset_id') or 'none'} | "
            f"{fmt(CellSummary.mean(cell.teacher_success))} | "
            f"{_pm(CellSummary.mean(cell.teacher_time_mean), CellSummary.mean(cell.teacher_time_std))} | "
            f"{_pm(CellSummary.mean(cell.final), CellSummary.std(cell.final))} | "
            f"{_pm(CellSummary.mean(cell.area), CellSummary.std(cell.area))} | "
            f"{_pm(CellSummary.mean(cell.time_mean), CellSummary.mean(cell.time_std))} |"
        )
    lines += [
        "",
        "Final success: the trained policy (last checkpoint) over "
        f"{first.get('eval_episodes', 'n/a')} evaluation episodes per seed, mean ± std over seeds. "
        "Completion times (successful episodes only): mean over seeds of each seed's mean ± each seed's std. "
        "Teacher: the SMPC expert on the policy's own evaluation episodes where the figure runs it (Q1), else "
        "the dataset's collection record. Q1's verdicts compare the two on the episodes both solved.",
        "",
        "## Verdicts",
        "",
    ]
    for verdict in found:
        lines.append(f"- **{verdict.state}**: {verdict.claim}. Rule: {verdict.rule}. Measured: {verdict.measured}.")
    notes = _notes(figure, cells, results)
    if notes:
        lines += ["", "## Notes", "", *notes]
    return "\n".join(lines) + "\n"


def _notes(figure: Figure, cells: dict[str, CellSummary], results: list[dict]) -> list[str]:
    notes = []
    if figure.name == "q4-multimodality":
        for cell in cells.values():
            shares = ", ".join(f"{k} {v:.1%}" for k, v in cell.dataset_mode_shares.items())
            notes.append(f"- {cell.label}: contact-mode mix of the stored steps: {shares or 'n/a'}.")
        weights = next((r["settings"]["weights"] for r in results if r["cell"] == "multi-mode"), {})
        notes.append(f"- multi-mode weights set to 0: {', '.join(weights) or 'none'}.")
        filtered = next((r for r in results if r["settings"].get("contact_filter")), None)
        if filtered is not None:
            data, rule = filtered["dataset"] or {}, filtered["settings"]["contact_filter"]
            notes.append(
                f"- {filtered['label']}: episodes kept where >= {rule['min_share']:.0%} of their contact steps are "
                f"{' or '.join(rule['modes'])}; {data.get('dropped_by_contact_filter', 0)} of the teacher's "
                f"{data.get('successful_episodes', 0)} successes dropped."
            )
    stalled = sorted({r["cell"] for r in results if (r.get("dataset") or {}).get("stalled")})
    if stalled:
        notes.append(f"- not trained (the teacher stalled while collecting): {', '.join(stalled)}.")
    return notes


def _pm(mean: float | None, std: float | None) -> str:
    return "n/a" if mean is None else f"{mean:.3f} ± {fmt(std)}"


def _curves(axis: plt.Axes, figure: Figure, results: list[dict]) -> None:
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for index, cell in enumerate(figure.cells):
        runs = [r for r in results if r["cell"] == cell.name and r["curve"]]
        if not runs:
            continue
        colour = colours[index % len(colours)]
        steps = sorted(set.intersection(*({p["transitions"] for p in r["curve"]} for r in runs)))
        values = [[next(p["success"] for p in r["curve"] if p["transitions"] == s) for s in steps] for r in runs]
        mean = [statistics.fmean(column) for column in zip(*values, strict=True)]
        std = [statistics.pstdev(column) for column in zip(*values, strict=True)]
        axis.plot(steps, mean, color=colour, label=cell.label)
        axis.fill_between(
            steps,
            [m - s for m, s in zip(mean, std, strict=True)],
            [m + s for m, s in zip(mean, std, strict=True)],
            color=colour,
            alpha=0.2,
        )
        if figure.seed_lines:
            for row in values:
                axis.plot(steps, row, color=colour, linestyle=":", linewidth=1)
    axis.set_xlabel("environment transitions")
    axis.set_ylabel("success rate")
    axis.set_ylim(-0.02, 1.02)
    axis.legend(fontsize="small")
    axis.grid(alpha=0.3)


def _plot(path: Path, figure: Figure, preset: Preset, cells: dict[str, CellSummary], results: list[dict]) -> None:
    wide = figure.name in ("q3-data-quality", "q4-multimodality")
    fig, axes = plt.subplots(1, 2 if wide else 1, figsize=(10 if wide else 5.5, 4))
    main = axes[-1] if wide else axes
    if figure.name == "q1-speed":
        _speed_bars(main, cells["policy-vs-teacher"])
    else:
        _curves(main, figure, results)
    if figure.name == "q3-data-quality":
        _teacher_quality(axes[0], cells)
    if figure.name == "q4-multimodality":
        _mode_mix(axes[0], cells)
    fig.suptitle(f"{figure.title} ({preset.name})", fontsize="medium")
    fig.tight_layout()
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=120)
    plt.close(fig)
    write_bytes_atomic(path, buffer.getvalue())


def _speed_bars(axis: plt.Axes, cell: CellSummary) -> None:
    """The paper's Q1 bars: completion time of the teacher (blue) and the policy (pink), on
    the episodes both solved, with each seed's mean as a dot."""
    names, means, stds, dots = ("SMPC teacher", "policy"), [], [], []
    for side in ("teacher", "policy"):
        per_seed = [p[f"{side}_time_mean_s"] for p in cell.paired]
        means.append(CellSummary.mean(per_seed) or 0.0)
        stds.append(CellSummary.mean([p[f"{side}_time_std_s"] for p in cell.paired]) or 0.0)
        dots.append([v or 0.0 for v in per_seed])
    axis.bar(names, means, yerr=stds, color=("tab:blue", "tab:pink"), capsize=6, alpha=0.8)
    for x, per_seed in enumerate(dots):
        axis.scatter([x] * len(per_seed), per_seed, color="black", s=12, zorder=3)
    axis.set_ylabel("completion time (s), episodes both solved")
    axis.grid(axis="y", alpha=0.3)


def _teacher_quality(axis: plt.Axes, cells: dict[str, CellSummary]) -> None:
    labels = [c.label for c in cells.values()]
    times = [CellSummary.mean(c.teacher_time_mean) or 0.0 for c in cells.values()]
    spread = [CellSummary.mean(c.teacher_time_std) or 0.0 for c in cells.values()]
    success = [CellSummary.mean(c.teacher_success) or 0.0 for c in cells.values()]
    axis.bar(labels, times, yerr=spread, color="tab:blue", alpha=0.7, capsize=4)
    axis.set_ylabel("teacher completion time (s)")
    for x, rate in enumerate(success):
        axis.annotate(f"{rate:.0%}", (x, times[x]), ha="center", va="bottom", fontsize="small")
    axis.set_title("dataset teacher: time (bars), success (labels)", fontsize="small")


def _mode_mix(axis: plt.Axes, cells: dict[str, CellSummary]) -> None:
    """Each dataset's contact steps by mode. Steps without contact are left out: in a push
    they are most of the data (the walk to the object) and would flatten the bars."""
    labels = [textwrap.fill(c.label, 18) for c in cells.values()]
    touching = {name: {m: v for m, v in c.dataset_mode_shares.items() if m != "none"} for name, c in cells.items()}
    modes = sorted({m for shares in touching.values() for m in shares})
    bottom = [0.0] * len(labels)
    for mode in modes:
        shares = [s.get(mode, 0.0) / (sum(s.values()) or 1.0) for s in touching.values()]
        axis.bar(labels, shares, bottom=bottom, label=mode)
        bottom = [b + s for b, s in zip(bottom, shares, strict=True)]
    axis.set_ylabel("share of contact steps")
    axis.set_title("contact-mode mix of the datasets", fontsize="small")
    axis.tick_params(axis="x", labelsize="small")
    axis.legend(fontsize="small")
