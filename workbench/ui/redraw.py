"""How often and how finely the page redraws its scene: defaults per backend and the bounds.

A machine without a GPU draws the page in software on the cores that plan, so there every
frame is paid for in replans (docs/BENCHMARKS.md, "Workbench page"): the CPU backend
redraws half as often as warp. Declared here, apart from the page, so that the command
line bounds and documents the same numbers without importing viser.
"""

from __future__ import annotations

from tasks.sim import Backend

DEFAULT_RENDER_HZ: dict[Backend, int] = {"warp": 30, "mujoco": 15}
MAX_RENDER_HZ = 60
# The elite traces join every this many planned steps (and the last). Each trace is a
# fat line of screen-space quads that software WebGL draws vertex by vertex: joined at
# every step, Spot's 16 traces were about 99,000 of a frame's 176,000 vertices; at every
# fifth about 16,000, and points 0.1 s apart still follow the planned path.
TRACE_STEP_STRIDE: dict[Backend, int] = {"warp": 1, "mujoco": 5}


def clamped_render_hz(value: float) -> int:
    """A redraw rate within [1, MAX_RENDER_HZ]: a slider's value comes from the browser,
    which need not keep to the slider's bounds."""
    return min(MAX_RENDER_HZ, max(1, int(value)))
