"""What one frame of the page asks WebGL to draw, by drawn part: draw calls and vertices.

A headless Chromium tab (SwiftShader, as on a machine without a GPU) on the page as `serve`
runs it, with a script added before the page's own that counts every draw call of every
WebGL context and the vertices it names (instanced calls: count x instances). For each
drawn part (as in page_drawing_parts.py), over a few seconds: the frames that drew
anything, their mean draw calls and vertices, and the scene canvas's backing store. It
counts what a frame asks for, not what it costs: see tab_frames.py for that.

`--no-software-economies`: the page as it was drawn before the software tab's economies
(no frame-cap script, so no half pixel ratio; the traces joined at every planned step).

    python docs/probes/frame_draw_counts.py [--no-software-economies] [--preset P] [--window-s S] [--port PORT]
"""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path

import torch
from page_drawing_parts import PARTS, draw_only, first_measured
from playwright.sync_api import sync_playwright
from tab_frames import served

COUNTER = """(() => {
  const counts = { draws: 0, vertices: 0 };
  window.__drawCounts = counts;
  for (const context of [WebGL2RenderingContext.prototype, WebGLRenderingContext.prototype]) {
    const counted = (name, vertices) => {
      const native = context[name];
      if (!native) return;
      context[name] = function (...args) {
        counts.draws++;
        counts.vertices += vertices(args);
        return native.apply(this, args);
      };
    };
    counted("drawElements", (args) => args[1]);
    counted("drawArrays", (args) => args[2]);
    counted("drawElementsInstanced", (args) => args[1] * args[4]);
    counted("drawArraysInstanced", (args) => args[2] * args[3]);
  }
})();"""
SAMPLE = """async (seconds) => {
  const counts = window.__drawCounts, draws = counts.draws, vertices = counts.vertices;
  let drawn = 0, seen = counts.draws;
  const started = performance.now();
  await new Promise((done) => {
    const frame = () => {
      if (counts.draws !== seen) { drawn++; seen = counts.draws; }
      if (performance.now() - started < 1000 * seconds) requestAnimationFrame(frame); else done();
    };
    requestAnimationFrame(frame);
  });
  const canvas = [...document.querySelectorAll("canvas")].filter((c) => c.width > 0)
    .sort((a, b) => b.clientWidth - a.clientWidth)[0];
  return { drawn, draws: (counts.draws - draws) / Math.max(drawn, 1),
    vertices: (counts.vertices - vertices) / Math.max(drawn, 1),
    canvas: canvas ? `${canvas.width}x${canvas.height} of ${canvas.clientWidth}x${canvas.clientHeight}` : "none" };
}"""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="presets/spot_box_push_cpu.json")
    parser.add_argument("--window-s", type=float, default=4.0, help="seconds per part")
    parser.add_argument("--port", type=int, default=8093)
    parser.add_argument("--no-software-economies", action="store_true", help="no script, traces at every planned step")
    args = parser.parse_args()
    torch.set_num_threads(1)  # MuJoCo's pool owns the cores, as in the CLI
    with sync_playwright() as driver:
        chromium = shutil.which("chromium") or "/usr/bin/chromium"
        browser = driver.chromium.launch(executable_path=chromium, args=["--no-sandbox", "--use-gl=swiftshader"])
        app = served(Path(args.preset), args.port, None)
        if args.no_software_economies:
            first_measured(app)
        page = browser.new_page(viewport={"width": 1400, "height": 900})
        page.add_init_script(COUNTER)
        page.goto(app.url)
        page.wait_for_timeout(8000)  # the page's load and the first plans
        readouts = app._readouts
        print(f"per drawn frame, {app.render_hz} redraws/s, traces at every {app.trace_stride} planned steps:")
        for name, drawn in PARTS.items():
            draw_only(app, readouts, *drawn)
            page.wait_for_timeout(1500)
            counts = page.evaluate(SAMPLE, args.window_s)
            print(
                f"  {name}: {counts['drawn']} frames drawn, {counts['draws']:.0f} draw calls, "
                f"{counts['vertices']:,.0f} vertices, canvas {counts['canvas']}"
            )
        page.close()
        app.stop()
        browser.close()


if __name__ == "__main__":
    main()
