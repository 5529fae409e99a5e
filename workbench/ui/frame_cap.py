"""Where the browser draws the page in software, no more frames than the scene changes.

viser's canvas draws on demand, but each change keeps it drawing at the display's rate
for a settle window (250 ms) after it. With plant poses every 1/15 s that window never
closes, so a tab draws as many frames as it can while anything moves. With a GPU that is
cheap; with software WebGL (SwiftShader, llvmpipe: a machine without a GPU) every frame
is work on the cores that plan, and the tab takes whatever share of them it gets, which
is why no cheaper frame (fewer pixels, no environment light) bought the planner anything
(docs/BENCHMARKS.md, "Workbench page").

`SCRIPT`, served with the page, lets the page's animation-frame callbacks run at most
at its redraw rate there: about one frame per scene change instead of several identical
ones. The rate is the page's Redraws/s, read from a hidden marker element
(`rate_marker`) that the server updates with the slider. With a hardware renderer the
script does nothing.
"""

from __future__ import annotations

import gzip
import http

from websockets.datastructures import Headers
from websockets.http11 import Response

SCRIPT_NAME = "frame-cap.js"
RATE_ATTRIBUTE = "data-redraws-per-s"
_TAG = f'<script src="{SCRIPT_NAME}"></script>'.encode()

# Runs before viser's own scripts. Every callback of one browser frame shares that
# frame's timestamp, so a frame is let through or put off whole.
SCRIPT = f"""(() => {{
  const probe = document.createElement("canvas").getContext("webgl");
  if (!probe) return;
  const info = probe.getExtension("WEBGL_debug_renderer_info");
  const renderer = String(probe.getParameter(info ? info.UNMASKED_RENDERER_WEBGL : probe.RENDERER));
  const lose = probe.getExtension("WEBGL_lose_context");
  if (lose) lose.loseContext();
  if (!/swiftshader|llvmpipe|softpipe|software/i.test(renderer)) return;
  const request = window.requestAnimationFrame.bind(window);
  let rate = 0, readAt = -1e9, shownAt = -1e9;
  const redrawsPerSecond = (now) => {{
    if (now - readAt > 500) {{
      const marker = document.querySelector("[{RATE_ATTRIBUTE}]");
      rate = marker ? Number(marker.getAttribute("{RATE_ATTRIBUTE}")) || 0 : 0;
      readAt = now;
    }}
    return rate;
  }};
  window.requestAnimationFrame = (callback) => request(function frame(now) {{
    const hz = redrawsPerSecond(now);
    if (now !== shownAt && hz > 0 && now - shownAt < 1000 / hz - 2) return request(frame);
    shownAt = now;
    callback(now);
  }});
}})();
"""


def rate_marker(redraws_per_s: int) -> str:
    """The hidden element the script reads the page's redraw rate from."""
    return f'<span hidden {RATE_ATTRIBUTE}="{int(redraws_per_s)}"></span>'


def with_frame_cap(path: str, response: Response | None) -> Response | None:
    """viser's answer to a page request, with the script: served at its own name, and
    loaded by the page's HTML (first in its head, before viser's modules)."""
    if path.rstrip("/").endswith("/" + SCRIPT_NAME):
        body = SCRIPT.encode()
        headers = Headers({"Content-Type": "application/javascript", "Content-Length": str(len(body))})
        return Response(http.HTTPStatus.OK, "OK", headers, body)
    if response is None or response.status_code != http.HTTPStatus.OK:
        return response
    if not response.headers.get("Content-Type", "").startswith("text/html"):
        return response
    body = response.body
    if response.headers.get("Content-Encoding") == "gzip":
        body = gzip.decompress(body)
    head = body.find(b"<head>")
    if head < 0:
        return response
    body = body[: head + len(b"<head>")] + _TAG + body[head + len(b"<head>") :]
    headers = Headers({"Content-Type": response.headers["Content-Type"], "Content-Length": str(len(body))})
    return Response(response.status_code, response.reason_phrase, headers, body)
