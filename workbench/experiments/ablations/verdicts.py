"""Each figure's paper claims as rules over the measured numbers.

A verdict is computed, never written by hand: a rule names the numbers it compares, and
the state is "holds" or "does not hold" from them, or "not measured" where a number the
rule needs does not exist (no successful episode to time, a dataset whose teacher
stalled). A claim that does not hold on this code is a finding, reported as such.
"""

from __future__ import annotations

import itertools
import statistics
from collections.abc import Callable
from dataclasses import dataclass

HOLDS, FAILS, NOT_MEASURED = "holds", "does not hold", "not measured"
NEAR_PERFECT = 0.9  # "success rates close to 100%"
NOTHING = 0.1  # "fails to learn anything"
LITTLE_EFFECT = 0.1  # "little effect" / "robust": final success within this of the reference


@dataclass(frozen=True)
class Verdict:
    claim: str
    rule: str
    measured: str
    state: str


@dataclass(frozen=True)
class CellSummary:
    """One cell over its seeds."""

    name: str
    label: str
    value: object
    seeds: int
    final: list[float | None]  # final success per seed (None: not trained)
    area: list[float | None]  # mean success over the training curve per seed
    max_drop: list[float | None]  # largest fall between consecutive evaluations per seed
    time_mean: list[float | None]  # per-seed completion time mean (successful episodes)
    time_std: list[float | None]
    teacher_time_mean: list[float | None]
    teacher_time_std: list[float | None]
    teacher_success: list[float | None]  # q1: on the evaluation episodes; else the dataset's
    dataset_mode_shares: dict[str, float]
    same_initial_states: list[bool]
    paired: list[dict]  # q1: policy and teacher times on the episodes both solved, per seed

    @staticmethod
    def mean(values: list[float | None]) -> float | None:
        present = [v for v in values if v is not None]
        return statistics.fmean(present) if present and len(present) == len(values) else None

    @staticmethod
    def std(values: list[float | None]) -> float | None:
        present = [v for v in values if v is not None]
        if not present or len(present) != len(values):
            return None
        return statistics.pstdev(present) if len(present) > 1 else 0.0


def fmt(value: float | None, digits: int = 3) -> str:
    return "n/a" if value is None else f"{value:.{digits}f}"


def _change(share: float | None, gain: str, loss: str) -> str:
    """A relative change in words: 0.2 -> "20.0% faster", -0.3 -> "30.0% slower"."""
    if share is None:
        return f"n/a {gain}"
    return f"{100 * abs(share):.1f}% {gain if share >= 0 else loss}"


def _judge(claim: str, rule: str, measured: str, test: Callable[[], bool | None]) -> Verdict:
    outcome = test()
    state = NOT_MEASURED if outcome is None else (HOLDS if outcome else FAILS)
    return Verdict(claim, rule, measured, state)


def _both(*values: float | None) -> bool:
    return all(v is not None for v in values)


def verdicts(figure: str, cells: dict[str, CellSummary], intended_mode: str | None) -> list[Verdict]:
    """`intended_mode`: the task's (`Task.intended_mode`, lower case), for q4's mode shares."""
    if figure == "q4-multimodality":
        return _multimodality(cells, intended_mode or "arm")
    return _RULES[figure](cells)


def _training(cells: dict[str, CellSummary]) -> list[Verdict]:
    expert, none = cells["expert"], cells["no-expert"]
    with_final, without_final = CellSummary.mean(expert.final), CellSummary.mean(none.final)
    spread = CellSummary.std(expert.final)
    return [
        _judge(
            "With expert data, policies reach success rates close to 100%",
            f"mean final success with expert data >= {NEAR_PERFECT}",
            f"mean final success {fmt(with_final)} (std over seeds {fmt(spread)})",
            lambda: None if with_final is None else with_final >= NEAR_PERFECT,
        ),
        _judge(
            "Without expert data, sparse-reward TD3 fails to learn anything",
            f"mean final success without expert data <= {NOTHING}",
            f"mean final success without expert data {fmt(without_final)}",
            lambda: None if without_final is None else without_final <= NOTHING,
        ),
        _judge(
            "Expert data is what makes the task learnable",
            "mean final success with expert data > without",
            f"{fmt(with_final)} with, {fmt(without_final)} without",
            lambda: None if not _both(with_final, without_final) else with_final > without_final,
        ),
        _judge(
            "Little variance between seeds",
            f"std over seeds of the final success with expert data <= {LITTLE_EFFECT}",
            f"std {fmt(spread)} over {expert.seeds} seeds",
            lambda: None if spread is None else spread <= LITTLE_EFFECT,
        ),
    ]


def _speed(cells: dict[str, CellSummary]) -> list[Verdict]:
    cell = cells["policy-vs-teacher"]
    policy_means = [p["policy_time_mean_s"] for p in cell.paired]
    teacher_means = [p["teacher_time_mean_s"] for p in cell.paired]
    policy_stds = [p["policy_time_std_s"] for p in cell.paired]
    teacher_stds = [p["teacher_time_std_s"] for p in cell.paired]
    both = [p["episodes_both_solved"] for p in cell.paired]
    policy, teacher = CellSummary.mean(policy_means), CellSummary.mean(teacher_means)
    policy_std, teacher_std = CellSummary.mean(policy_stds), CellSummary.mean(teacher_stds)
    reduction = None if not _both(policy_std, teacher_std) or not teacher_std else 1 - policy_std / teacher_std
    faster = None if not _both(policy, teacher) or not teacher else 1 - policy / teacher
    pairs = list(zip(policy_means, teacher_means, strict=True))
    per_seed = ", ".join(f"{fmt(p)} vs {fmt(t)}" for p, t in pairs)
    same = all(cell.same_initial_states) if cell.same_initial_states else None
    solved = f"on the {', '.join(map(str, both))} episodes both solved per seed"
    return [
        _judge(
            "The trained policy finishes the task faster than its SMPC teacher",
            "policy mean completion time < teacher mean completion time on the episodes both solved, in every seed",
            f"policy {fmt(policy)} s vs teacher {fmt(teacher)} s "
            f"({_change(faster, 'faster', 'slower')}) {solved}; "
            f"per seed (policy vs teacher): {per_seed}",
            lambda: (
                None if not pairs or any(p is None or t is None for p, t in pairs) else all(p < t for p, t in pairs)
            ),
        ),
        _judge(
            "The policy is more consistent: 11-45% less spread of task duration",
            "policy completion-time std < teacher std on the episodes both solved (mean over seeds); "
            "the reduction is reported against the paper's 11-45%",
            f"std policy {fmt(policy_std)} s vs teacher {fmt(teacher_std)} s: "
            f"{_change(reduction, 'less spread', 'more spread')}; per seed: "
            + ", ".join(f"{fmt(p)} vs {fmt(t)}" for p, t in zip(policy_stds, teacher_stds, strict=True)),
            lambda: None if reduction is None else reduction > 0,
        ),
        _judge(
            "Policy and teacher were timed on the same episodes",
            "the teacher's episode start distances equal those the policy's evaluation recorded (1e-5 m)",
            f"same initial states in {sum(cell.same_initial_states)} of {len(cell.same_initial_states)} seeds",
            lambda: same,
        ),
    ]


def _ladder(cells: dict[str, CellSummary]) -> tuple[CellSummary, CellSummary]:
    ordered = list(cells.values())
    return ordered[0], ordered[-1]


def _data_size(cells: dict[str, CellSummary]) -> list[Verdict]:
    smallest, largest = _ladder(cells)
    small, large = CellSummary.mean(smallest.final), CellSummary.mean(largest.final)
    enough = [c for c in cells.values() if (CellSummary.mean(c.final) or 0) >= NEAR_PERFECT]
    return [
        _judge(
            "For a simple task, reducing the number of samples has little effect",
            f"mean final success of the smallest dataset >= the largest's - {LITTLE_EFFECT}",
            f"{smallest.label}: {fmt(small)}, {largest.label}: {fmt(large)}",
            lambda: None if not _both(small, large) else small >= large - LITTLE_EFFECT,
        ),
        _judge(
            "More data does not hurt (the required size is a minimum)",
            "mean final success of the largest dataset >= the smallest's",
            f"{fmt(large)} vs {fmt(small)}; sizes reaching {NEAR_PERFECT}: "
            f"{', '.join(c.label for c in enough) or 'none'}",
            lambda: None if not _both(small, large) else large >= small,
        ),
    ]


def _data_quality(cells: dict[str, CellSummary]) -> list[Verdict]:
    lowest, highest = _ladder(cells)
    low, high = CellSummary.mean(lowest.final), CellSummary.mean(highest.final)
    low_teacher, high_teacher = CellSummary.mean(lowest.teacher_time_mean), CellSummary.mean(highest.teacher_time_mean)
    low_success, high_success = lowest.teacher_success[0], highest.teacher_success[0]
    return [
        _judge(
            "Fewer samples per tile make lower-quality data",
            "the lowest K's teacher is slower (mean completion time) or less successful than the highest K's",
            f"{lowest.label}: teacher success {fmt(low_success)}, {fmt(low_teacher)} s; "
            f"{highest.label}: {fmt(high_success)}, {fmt(high_teacher)} s",
            lambda: (
                None
                if not _both(low_success, high_success)
                else low_success < high_success or (_both(low_teacher, high_teacher) and low_teacher > high_teacher)
            ),
        ),
        _judge(
            "Most tasks are robust to lower-quality data",
            f"mean final success at the lowest K >= the highest K's - {LITTLE_EFFECT}",
            f"{lowest.label}: {fmt(low)}, {highest.label}: {fmt(high)}",
            lambda: None if not _both(low, high) else low >= high - LITTLE_EFFECT,
        ),
    ]


def intended_share(cell: CellSummary, mode: str) -> float | None:
    """The intended mode's share of the dataset's contact steps (steps with no contact left out)."""
    touching = {k: v for k, v in cell.dataset_mode_shares.items() if k != "none"}
    total = sum(touching.values())
    return touching.get(mode, 0.0) / total if total else None


def _multimodality(cells: dict[str, CellSummary], mode: str) -> list[Verdict]:
    single, multi = cells["single-mode"], cells["multi-mode"]
    single_share, multi_share = intended_share(single, mode), intended_share(multi, mode)
    single_final, multi_final = CellSummary.mean(single.final), CellSummary.mean(multi.final)
    single_teacher, multi_teacher = single.teacher_success[0], multi.teacher_success[0]
    # Where not even single-mode data learns, the budget is too short to tell the data apart:
    # the training claims are not measured rather than failed.
    learnt = None if single_final is None else single_final > NOTHING
    found = [
        _judge(
            "Switching the contact-mode terms off makes the data multi-modal",
            f"the multi-mode dataset's {mode} share of contact steps is at least 5 points below the single-mode one's",
            f"{mode} share of contact steps: single {fmt(single_share)}, multi {fmt(multi_share)}",
            lambda: None if not _both(single_share, multi_share) else multi_share <= single_share - 0.05,
        ),
        _judge(
            "The multi-modal demonstrations succeed slightly more often",
            "teacher success of the multi-mode dataset > the single-mode one's",
            f"teacher success single {fmt(single_teacher)}, multi {fmt(multi_teacher)}",
            lambda: None if not _both(single_teacher, multi_teacher) else multi_teacher > single_teacher,
        ),
        _judge(
            "A policy trained on multi-modal data fails to learn",
            f"mean final success on multi-mode data <= {NOTHING} while single-mode data's > {NOTHING}",
            f"final success single {fmt(single_final)}, multi {fmt(multi_final)}",
            lambda: None if not _both(single_final, multi_final) or not learnt else multi_final <= NOTHING,
        ),
    ]
    filtered = cells.get("multi-mode-filtered")
    if filtered is None:
        return found
    filtered_share, filtered_final = intended_share(filtered, mode), CellSummary.mean(filtered.final)
    return [
        *found,
        _judge(
            f"Keeping only the {mode} episodes of the multi-modal teacher is a remedy (not the paper's claim)",
            f"the filtered dataset's {mode} share >= the multi-mode one's + 5 points, and its policies' "
            f"mean final success more than {LITTLE_EFFECT} above the multi-mode ones'",
            f"{mode} share: multi {fmt(multi_share)}, filtered {fmt(filtered_share)}; "
            f"final success multi {fmt(multi_final)}, filtered {fmt(filtered_final)}",
            lambda: (
                None
                if not _both(multi_share, filtered_share, multi_final, filtered_final) or not learnt
                else filtered_share >= multi_share + 0.05 and filtered_final > multi_final + LITTLE_EFFECT
            ),
        ),
    ]


def _expert_fraction(cells: dict[str, CellSummary]) -> list[Verdict]:
    shares = [c for c in cells.values() if isinstance(c.value, float) and c.value > 0]
    finals = {c.label: CellSummary.mean(c.final) for c in shares}
    present = [v for v in finals.values() if v is not None]
    spread = max(present) - min(present) if len(present) == len(finals) and present else None
    zero, half = CellSummary.mean(cells["fraction-0"].final), CellSummary.mean(cells["fraction-0.5"].final)
    return [
        _judge(
            "Training is robust to the expert share of each batch (25-75%)",
            f"max - min of the mean final success over 25/50/75% <= {LITTLE_EFFECT}",
            ", ".join(f"{label}: {fmt(value)}" for label, value in finals.items()) + f"; range {fmt(spread)}",
            lambda: None if spread is None else spread <= LITTLE_EFFECT,
        ),
        _judge(
            "The expert data matters: 0% expert data learns less than 50%",
            "mean final success at 0% < at 50%",
            f"0%: {fmt(zero)}, 50%: {fmt(half)}",
            lambda: None if not _both(zero, half) else zero < half,
        ),
    ]


def _phase_out(cells: dict[str, CellSummary]) -> list[Verdict]:
    ordered = list(cells.values())
    areas = [CellSummary.mean(c.area) for c in ordered]
    finals = [CellSummary.mean(c.final) for c in ordered]
    listing = ", ".join(f"{c.label}: {fmt(a)}" for c, a in zip(ordered, areas, strict=True))
    return [
        _judge(
            "Keeping the SMPC data too long harms training",
            "mean success over the training curve for 'never' < for 0.1",
            f"mean success over training: {listing}",
            lambda: None if not _both(areas[0], areas[-1]) else areas[-1] < areas[0],
        ),
        _judge(
            "The later the phase-out, the slower the progress",
            "mean success over the training curve does not rise with the threshold (0.02 slack)",
            listing,
            lambda: None if None in areas else all(b <= a + 0.02 for a, b in itertools.pairwise(areas)),
        ),
        _judge(
            "The earliest phase-out ends at least as well as keeping the data",
            "mean final success at 0.1 >= at 'never'",
            ", ".join(f"{c.label}: {fmt(f)}" for c, f in zip(ordered, finals, strict=True)),
            lambda: None if not _both(finals[0], finals[-1]) else finals[0] >= finals[-1],
        ),
    ]


def _bounded_critic(cells: dict[str, CellSummary]) -> list[Verdict]:
    bounded, unbounded = cells["bounded"], cells["unbounded"]
    drop_b, drop_u = CellSummary.mean(bounded.max_drop), CellSummary.mean(unbounded.max_drop)
    final_b, final_u = CellSummary.mean(bounded.final), CellSummary.mean(unbounded.final)
    return [
        _judge(
            "Unbounded critics show sharp drops in performance; bounded ones are well-behaved",
            "mean over seeds of the largest fall in success between consecutive evaluations: unbounded > bounded",
            f"largest fall bounded {fmt(drop_b)}, unbounded {fmt(drop_u)}",
            lambda: None if not _both(drop_b, drop_u) else drop_u > drop_b,
        ),
        _judge(
            "Both converge",
            f"mean final success >= {NEAR_PERFECT} for both",
            f"final success bounded {fmt(final_b)}, unbounded {fmt(final_u)}",
            lambda: None if not _both(final_b, final_u) else min(final_b, final_u) >= NEAR_PERFECT,
        ),
    ]


_RULES: dict[str, Callable[[dict[str, CellSummary]], list[Verdict]]] = {
    "training": _training,
    "q1-speed": _speed,
    "q2-data-size": _data_size,
    "q3-data-quality": _data_quality,
    "expert-fraction": _expert_fraction,
    "phase-out": _phase_out,
    "bounded-critic": _bounded_critic,
}
