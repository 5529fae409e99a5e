"""Where the browser draws the page in software, no more frames or pixels than it needs.

viser's canvas draws on demand, but each change keeps it drawing at the display's rate
for a settle window (250 ms) after it. With plant poses every 1/15 s that window never
closes, so a tab draws frames back to back while anything moves. With a GPU that is
cheap; with software WebGL (SwiftShader, llvmpipe, WARP: a machine without a GPU) every
frame is work on the cores that plan, and the tab takes about a core of two whatever a
frame costs (docs/BENCHMARKS.md, "Workbench page").

`script(hz)`, put first in the page's head, holds the page's animation-frame callbacks
to its redraw rate there: every user of `requestAnimationFrame` (the scene, panel drags
and transitions alike) runs at most `hz` times a second. The rate follows the page's
Redraws/s slider through a hidden marker element (`rate_marker`), read twice a second;
while the marker is not in the page the last rate read holds. With a hardware renderer
the script does nothing.

There it also draws the scene at half the display's pixel ratio (`SOFTWARE_PIXEL_RATIO`):
software WebGL pays for every pixel of a frame (with the CPU backend's sparser traces,
1.4 -> 6.4 frames/s for the page as served: docs/BENCHMARKS.md, "Workbench page"). It
asks through viser's own `fixedDpr` address setting, added to the page's address before
viser's client reads it, which also holds viser's canvas at that ratio where it would
otherwise move it between 0.75 and 1 with the frame rate. An address that already sets
`fixedDpr` keeps its own: `?fixedDpr=1` draws at full resolution. The setting stays in
the address, so a link copied from such a tab carries it to any browser.
"""

from __future__ import annotations

import gzip
import http

from websockets.datastructures import Headers
from websockets.http11 import Response

RATE_ATTRIBUTE = "data-redraws-per-s"
_RATE_READ_MS = 500  # how stale the slider's rate may be in the browser
# A frame due within this of its time is let through now rather than one display frame
# late: the browser's frame times jitter by a millisecond or two.
_EARLY_MS = 2
_SOFTWARE_RENDERERS = "swiftshader|llvmpipe|softpipe|software|basic render driver"
SOFTWARE_PIXEL_RATIO = 0.5  # of the display's, for the canvas of a software-drawing browser

# One native frame request serves every callback queued since the last frame, so the
# callbacks of one browser frame pass or wait together, each keeps the handle it was
# given, and cancelAnimationFrame keeps working, also from an earlier callback of the same
# frame. As with the browser's own, a callback that throws is reported and the others
# still run; a frame whose callbacks were all cancelled is not counted as drawn.
_SCRIPT = """(() => {
  const probe = document.createElement("canvas").getContext("webgl");
  if (!probe) return;
  const info = probe.getExtension("WEBGL_debug_renderer_info");
  const renderer = String(probe.getParameter(info ? info.UNMASKED_RENDERER_WEBGL : probe.RENDERER));
  const lose = probe.getExtension("WEBGL_lose_context");
  if (lose) lose.loseContext();
  if (!/__SOFTWARE__/i.test(renderer)) return;
  try {
    const address = new URL(window.location.href);
    if (!address.searchParams.has("fixedDpr")) {
      address.searchParams.set("fixedDpr", String(__PIXEL_RATIO__ * (window.devicePixelRatio || 1)));
      window.history.replaceState(window.history.state, "", address);
    }
  } catch (error) {}  // an address that cannot be rewritten: viser's own ratio, the frame cap still
  const request = window.requestAnimationFrame.bind(window);
  let rate = __RATE__, readAt = -1e9, shownAt = -1e9, next = 1, pending = false;
  let queued = new Map(), running = null;
  const redrawsPerSecond = (now) => {
    if (now - readAt > __READ_MS__) {
      const marker = document.querySelector("[__ATTRIBUTE__]");
      if (marker) rate = Number(marker.getAttribute("__ATTRIBUTE__")) || rate;
      readAt = now;
    }
    return rate;
  };
  const frame = (now) => {
    if (queued.size === 0) {
      pending = false;
      return;
    }
    if (now - shownAt < 1000 / redrawsPerSecond(now) - __EARLY_MS__) return request(frame);
    shownAt = now;
    pending = false;
    running = queued;
    queued = new Map();
    for (const callback of running.values()) {
      try {
        callback(now);
      } catch (error) {
        setTimeout(() => {
          throw error;
        });
      }
    }
    running = null;
  };
  window.requestAnimationFrame = (callback) => {
    const handle = next++;
    queued.set(handle, callback);
    if (!pending) {
      pending = true;
      request(frame);
    }
    return handle;
  };
  window.cancelAnimationFrame = (handle) => {
    queued.delete(handle);
    if (running) running.delete(handle);
  };
})();
"""


def script(redraws_per_s: int) -> str:
    """The page's frame cap, starting at `redraws_per_s`."""
    return (
        _SCRIPT.replace("__SOFTWARE__", _SOFTWARE_RENDERERS)
        .replace("__ATTRIBUTE__", RATE_ATTRIBUTE)
        .replace("__READ_MS__", str(_RATE_READ_MS))
        .replace("__EARLY_MS__", str(_EARLY_MS))
        .replace("__PIXEL_RATIO__", str(SOFTWARE_PIXEL_RATIO))
        .replace("__RATE__", str(int(redraws_per_s)))
    )


def rate_marker(redraws_per_s: int) -> str:
    """The hidden element the script reads the page's redraw rate from."""
    return f'<span hidden {RATE_ATTRIBUTE}="{int(redraws_per_s)}"></span>'


def with_frame_cap(response: Response | None, redraws_per_s: int) -> Response | None:
    """viser's answer to a page request, its HTML with the script first in its head (before
    viser's own, which request the first frames); every other answer unchanged."""
    if response is None or response.status_code != http.HTTPStatus.OK:
        return response
    if not response.headers.get("Content-Type", "").startswith("text/html"):
        return response
    body = response.body
    if response.headers.get("Content-Encoding") == "gzip":
        body = gzip.decompress(body)
    head = body.find(b"<head>") + len(b"<head>")
    if head < len(b"<head>"):
        return response
    body = body[:head] + f"<script>{script(redraws_per_s)}</script>".encode() + body[head:]
    headers = Headers(response.headers)
    for rewritten in ("Content-Encoding", "Content-Length"):  # Headers adds where it is set
        if rewritten in headers:
            del headers[rewritten]
    headers["Content-Length"] = str(len(body))  # sent uncompressed
    return Response(response.status_code, response.reason_phrase, headers, body)
