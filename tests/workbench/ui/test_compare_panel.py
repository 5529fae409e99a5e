"""The Compare panel on a real viser server, without a browser: what it lists, what it refuses,
and a comparison run through it, holding the live planner while it plays."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import viser

from deploy.export import export_policy
from rl.provenance import library_versions
from rl.run import TrainingRun
from tasks.registry import make_task
from tests.workbench.polling import PAGE_TIMEOUT_S, until
from tests.workbench.tabs import free_port
from tests.workbench.tiny_training import TINY_TRAINING
from workbench.pipeline.compare import EpisodePair, Side, summarize
from workbench.pipeline.training import train_preset
from workbench.planning.sim_spec import CPU_SIM
from workbench.planning.smpc import PlannerConfig
from workbench.presets import Preset, save_preset
from workbench.ui.compare_panel import NONE, TEACHERS, ComparePanel, step_plot, table_markdown

PRESET = Preset(
    name="toy_panel",
    task="toy_push",
    planner=PlannerConfig(samples_per_tile=16, horizon_steps=20),
    training=TINY_TRAINING,
)


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A runs folder with one toy run (ten env steps) and its exported policy."""
    runs = tmp_path_factory.mktemp("runs")
    out = runs / "train-toy_panel" / "run"
    train_preset(PRESET, TrainingRun(out, 10, progress=False), expert_mixing=False)
    export_policy(out / "checkpoint.pt", "onnx")
    return runs


class Page:
    """The panel on a server of its own, with the app's two callbacks recorded."""

    def __init__(self, runs: Path, presets: Path) -> None:
        self.server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
        self.holds: list[bool] = []
        self.panel = ComparePanel(
            self.server, make_task("toy_push").build_model(), runs, (presets,), CPU_SIM, self.preset, self.holds.append
        )

    @staticmethod
    def preset(name: str) -> Preset:
        return PRESET.model_copy(update={"name": name})


@pytest.fixture
def page(runs: Path, tmp_path: Path) -> Iterator[Page]:
    save_preset(PRESET, tmp_path)
    page = Page(runs, tmp_path)
    try:
        yield page
    finally:
        page.panel.stop()
        page.server.stop()


def test_the_runs_policies_are_listed_and_only_those_load(page: Page, runs: Path) -> None:
    options = page.panel.choice.options
    assert options[0] == NONE
    assert set(options[1:]) == {f"train-toy_panel/run/{name}" for name in ("best.pt", "checkpoint.pt", "policy.onnx")}
    for sent in ("../outside.pt", "/etc/passwd", str(runs / "train-toy_panel/run/best.pt"), NONE, 3):
        assert page.panel.policy_file(sent) is None
    page.panel.choice.value = NONE
    page.panel.start()
    assert not page.panel.running and "Not started" in page.panel.status.content


def test_selecting_a_run_chooses_it_and_a_file_elsewhere_is_refused(page: Page, runs: Path, tmp_path: Path) -> None:
    page.panel.select(runs / "train-toy_panel" / "run" / "best.pt")
    assert page.panel.choice.value == "train-toy_panel/run/best.pt"
    shown = page.panel.provenance.content
    assert "Trained at `" in shown and f"mujoco {library_versions()['mujoco']}" in shown
    page.panel.select(runs / "train-toy_panel" / "run" / "policy.onnx")
    assert "seed 0, mujoco;" in page.panel.provenance.content
    page.panel.select(runs / "train-toy_panel" / "run" / "best.pt")
    page.panel.select(tmp_path / "best.pt")
    assert "Not selected" in page.panel.status.content
    assert page.panel.choice.value == "train-toy_panel/run/best.pt"


def _compare(page: Page, policy: str, teacher: str, play: bool) -> ComparePanel:
    panel = page.panel
    panel.choice.value = policy
    panel.teacher.value = teacher
    panel.episodes.value = 2
    panel.play.value = play
    panel.start()
    until(lambda: not panel.running, PAGE_TIMEOUT_S, "the comparison to end")
    assert "Done: 2 episodes" in panel.status.content, panel.status.content
    assert page.holds == [True, False]
    assert not panel.start_button.disabled and panel.stop_button.disabled
    return panel


@pytest.mark.parametrize("teacher", TEACHERS)
def test_a_comparison_fills_the_table_and_holds_the_live_planner_meanwhile(page: Page, teacher: str) -> None:
    panel = _compare(page, "train-toy_panel/run/policy.onnx", teacher, play=False)
    assert len(panel.pairs) == 2 and "**2 episodes**" in panel.table.content
    assert panel.times.content.count("\n") == 3  # header, rule, two episodes
    x, policy, teacher_counts = panel.plot.data
    assert len(x) == len(policy) == len(teacher_counts) > 1
    assert panel.drawings is None  # nothing drawn without playing


@pytest.mark.slow
def test_playing_draws_both_robots_and_hides_them_after(page: Page) -> None:
    """Two toy episode pairs at real time (a few seconds)."""
    panel = _compare(page, "train-toy_panel/run/best.pt", TEACHERS[0], play=True)
    policy, teacher, goal = panel.drawings
    assert not goal.visible
    assert not any(frame.visible for frame in (*policy.frames.values(), *teacher.frames.values()))
    final = panel.pairs[-1].policy.qpos[-1]
    assert np.allclose(policy.data.qpos, final)  # the policy's robot was drawn to its last frame


def test_a_policy_of_another_task_is_refused_in_the_page(page: Page, runs: Path) -> None:
    page.panel.task = "spot_reach"
    page.panel.choice.value = "train-toy_panel/run/best.pt"
    page.panel.start()
    until(lambda: not page.panel.running, PAGE_TIMEOUT_S, "the refusal")
    assert "toy_push policy; this page plans spot_reach" in page.panel.status.content
    assert page.holds == [True, False]  # let go again


def _pair(policy_s: float | None, teacher_s: float) -> EpisodePair:
    def side(time_s: float | None) -> Side:
        return Side(np.zeros((1, 1)), time_s is not None, time_s or 2.0, "success" if time_s else "crash")

    return EpisodePair(0, side(policy_s), side(teacher_s), np.zeros(3), 1.0)


def test_the_table_reads_each_side_and_the_pair() -> None:
    text = table_markdown(summarize([_pair(1.0, 2.0), _pair(None, 1.0)]))
    assert "| policy | 1/2 (50%) | 1.00 ± 0.00 s |" in text
    assert "| teacher | 2/2 (100%) | 1.50 ± 0.50 s |" in text
    assert "both solved **1** of 2: policy/teacher time **0.50** · policy first in **100%**" in text
    assert "no episode of 1 solved by both" in table_markdown(summarize([_pair(None, 1.0)]))


def test_the_histogram_is_drawn_as_steps_over_its_bins() -> None:
    x, policy, teacher = step_plot(np.array([0.0, 1.0, 2.0]), np.array([3, 1]), np.array([0, 2]))
    assert x.tolist() == pytest.approx([0.0, 0.999, 1.0, 1.999])
    assert policy.tolist() == [3, 3, 1, 1] and teacher.tolist() == [0, 0, 2, 2]
