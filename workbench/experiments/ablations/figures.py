"""The paper's experiments as grids of cells: which settings each cell of a figure changes.

A cell is one configuration of a figure (one curve), trained once per seed. It names
the dataset it needs by its settings (size, cost-weight and planner overrides of the
preset) and the TD3 settings it overrides (`rl.config.TD3Config` field names), so the
runner turns it into an ordinary collect / train / eval. Nothing here runs anything.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from costs.registry import COST_MODELS
from rl.dataset import ContactFilter
from tasks.registry import TASKS
from workbench.experiments.ablation_budgets import AblationBudget
from workbench.presets import Preset

# The paper's edge-of-stability critic learning rate for the bounded-critic figure.
EDGE_CRITIC_LR = 8e-4


@dataclass(frozen=True)
class Cell:
    name: str  # its folder, unique within the figure
    label: str  # legend and table row
    value: float | int | str  # the ablated setting's value
    samples: int | None  # expert dataset size; None trains without expert data
    weights: dict[str, float] = field(default_factory=dict)  # the dataset's cost-weight overrides
    planner: dict[str, object] = field(default_factory=dict)  # the dataset's planner overrides
    training: dict[str, object] = field(default_factory=dict)  # TD3Config overrides
    teacher: bool = False  # also run the SMPC teacher on the policy's evaluation episodes (q1)
    contact_filter: ContactFilter | None = None  # the dataset keeps only these modes' episodes (q4's remedy)


@dataclass(frozen=True)
class Figure:
    name: str
    title: str
    setting: str  # what the cells vary, in the paper's words
    cells: tuple[Cell, ...]
    seed_lines: bool = False  # draw every seed's curve dotted (the bounded-critic figure)


FIGURES = (
    "training",
    "q1-speed",
    "q2-data-size",
    "q3-data-quality",
    "q4-multimodality",
    "expert-fraction",
    "phase-out",
    "bounded-critic",
)
ALL_FIGURES = "all"  # what `smpc2rl ablate` and the page take for every figure at once


def build_figure(name: str, preset: Preset, budget: AblationBudget) -> Figure:
    """The cells of figure `name` for `preset` at `budget`; a figure the preset's task cannot
    show (q4 without a contact mode to switch off) is a ValueError that says why."""
    samples = budget.samples
    if name == "training":
        cells = (
            Cell("expert", "with expert data", "expert", samples),
            Cell("no-expert", "without expert data", "none", None, training={"expert_mixing": False}),
        )
        return Figure(name, "Training performance with and without SMPC data", "expert data", cells)
    if name == "q1-speed":
        cells = (Cell("policy-vs-teacher", "policy and teacher", "expert", samples, teacher=True),)
        return Figure(name, "Q1: completion time, policy against its SMPC teacher", "policy vs teacher", cells)
    if name == "q2-data-size":
        cells = tuple(Cell(f"samples-{n}", f"{n:,} samples", n, n) for n in budget.dataset_sizes)
        return Figure(name, "Q2: training with SMPC datasets of different sizes", "dataset size", cells)
    if name == "q3-data-quality":
        cells = tuple(
            Cell(f"k-{k}", f"K={k}", k, samples, planner={"samples_per_tile": k}) for k in budget.samples_per_tile
        )
        return Figure(name, "Q3: datasets collected with fewer samples per tile", "samples per tile K", cells)
    if name == "q4-multimodality":
        off = _mode_terms_off(preset)
        cells = (
            Cell("single-mode", "single-mode data", "single", samples),
            Cell("multi-mode", "multi-mode data", "multi", samples, weights=off),
        )
        intended = TASKS[preset.task].intended_mode
        if intended is not None:
            # The remedy: the same free teacher, its episodes kept only where they stay in
            # the intended mode (`collect --contact-mode`).
            mode = intended.name.lower()
            only = ContactFilter(modes=(mode,))
            label = f"multi-mode data, {mode} episodes only"
            cells += (Cell("multi-mode-filtered", label, "filtered", samples, weights=off, contact_filter=only),)
        return Figure(name, "Q4: single-mode against multi-mode SMPC data", "contact-mode terms", cells)
    if name == "expert-fraction":
        cells = tuple(
            Cell(f"fraction-{f:g}", f"{f:.0%} expert", f, samples, training={"expert_fraction": f})
            for f in (0.0, 0.25, 0.5, 0.75)
        )
        return Figure(name, "Expert data share of each batch before phase-out", "expert fraction", cells)
    if name == "phase-out":
        # None: the expert data is never phased out
        thresholds = ((0.1, "0.1"), (0.25, "0.25"), (0.5, "0.5"), (None, "never"))
        cells = tuple(
            Cell(f"threshold-{text}", f"eta={text}", t or text, samples, training={"phase_out_threshold": t})
            for t, text in thresholds
        )
        return Figure(name, "Phase-out threshold of the expert data", "phase-out threshold", cells)
    if name == "bounded-critic":
        cells = tuple(
            Cell(
                f"{kind}",
                f"{kind} critic",
                kind,
                samples,
                training={"bounded_critic": bounded, "critic_lr": EDGE_CRITIC_LR},
            )
            for kind, bounded in (("bounded", True), ("unbounded", False))
        )
        return Figure(
            name, f"Bounded against unbounded critic at critic lr {EDGE_CRITIC_LR:g}", "critic", cells, seed_lines=True
        )
    raise ValueError(f"figure={name!r} must be one of {', '.join(FIGURES)}")


def _mode_terms_off(preset: Preset) -> dict[str, float]:
    """The task's cost terms that hold it to its intended mode (`CostModel.mode_terms`), at 0."""
    terms = COST_MODELS[preset.task].mode_terms
    if not terms:
        with_terms = [task for task, model in COST_MODELS.items() if model.mode_terms]
        raise ValueError(
            f"q4-multimodality needs contact-mode cost terms to switch off; {preset.task} has none "
            f"(tasks with them: {', '.join(with_terms)})"
        )
    weights = preset.full_weights()
    if not any(weights[term] > 0 for term in terms):
        raise ValueError(f"preset {preset.name} already has every contact-mode term off ({', '.join(terms)})")
    return {term: 0.0 for term in terms}
