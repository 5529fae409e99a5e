"""The tabs behind `smpc2rl bench serve-load` and `serve-soak`: plain websocket clients of the page.

They run in a process of their own (`python -m workbench.benches.load_clients ...`),
so the server's memory and threads, read from its own /proc entry, are the server's
alone. Each client speaks as viser's page does: the launch's URL (with its token),
viser's subprotocol, the page's Origin, then the camera message with which a page
announces itself. One JSON document on stdout says what every client saw.

- `hold`: N clients at once for S seconds; each counts the frames it received, those
  that move the scene, and its longest wait between frames. Optionally one more client
  floods a slider with updates at a given rate, and one more keeps opening connections
  and dropping them halfway through a frame.
- `churn`: C connect / first-frame / disconnect cycles, in bursts of B at once.
- `soak`: one client for S seconds, moving a slider once a second.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import random
import struct
import time
from dataclasses import asdict, dataclass

import msgspec
import viser
import zstandard
from viser._messages import GuiUpdateMessage, ViewerCameraMessage
from websockets.asyncio.client import ClientConnection, connect
from websockets.exceptions import ConnectionClosed, InvalidStatus

SUBPROTOCOL = f"viser-v{viser.__version__}"
OPEN_TIMEOUT_S = 60.0
# Messages that move something drawn: the plant's and ghosts' bodies, the rollout traces.
SCENE_UPDATES = ("SetPositionMessage", "SetOrientationMessage", "LineSegmentsMessage")
CAMERA = ViewerCameraMessage(
    wxyz=(1.0, 0.0, 0.0, 0.0),
    position=(-2.0, -3.0, 2.0),
    fov=1.0,
    near=0.01,
    far=100.0,
    image_height=480,
    image_width=640,
    look_at=(0.0, 0.0, 0.0),
    up_direction=(0.0, 0.0, 1.0),
)


@dataclass
class Watched:
    """What one client saw."""

    frames: int = 0
    scene_frames: int = 0  # frames carrying at least one SCENE_UPDATES message
    worst_gap_s: float = 0.0  # the longest wait between two frames, after the first
    closed_early: bool = False  # the server closed it before the window ended


def websocket_url(page_url: str) -> str:
    """Where viser's page opens its websocket: its own address, less query and final slash."""
    return page_url.replace("http://", "ws://").split("?")[0].rstrip("/")


def _origin(url: str) -> str:
    return "http://" + url.removeprefix("ws://").split("/")[0]


async def open_tab(url: str, retry: bool = True) -> ClientConnection:
    """A tab as viser's page opens it; viser counts it as a client from the camera message on.
    With `retry`, a refusal for now (HTTP 503) is tried again after its Retry-After, as the
    page reconnects by itself."""
    deadline = time.monotonic() + OPEN_TIMEOUT_S
    while True:
        try:
            tab = await connect(
                url, subprotocols=[SUBPROTOCOL], origin=_origin(url), open_timeout=OPEN_TIMEOUT_S, max_size=None
            )
            break
        except InvalidStatus as refusal:
            if not retry or refusal.response.status_code != 503 or time.monotonic() > deadline:
                raise
            await asyncio.sleep(float(refusal.response.headers.get("Retry-After", 1)) * (0.5 + random.random()))
    await tab.send(msgspec.msgpack.encode(CAMERA.as_serializable_dict()))
    return tab


def message_types(frame: bytes, decompressor: zstandard.ZstdDecompressor) -> list[str]:
    """The message types in one of viser's frames (sizes, zstd msgpack, then raw buffers)."""
    size, compressed = struct.unpack_from("<QQ", frame)
    document = msgspec.msgpack.decode(decompressor.decompress(frame[16 : 16 + compressed], max_output_size=size))
    return [message["type"] for message in document["messages"]]


async def watch(tab: ClientConnection, until: float, seen: Watched | None = None) -> Watched:
    """Receive until the monotonic time `until` (or cancelled: `seen` holds what came),
    counting frames and the gaps between them."""
    seen, decompressor, last = seen or Watched(), zstandard.ZstdDecompressor(), None
    while (left := until - time.monotonic()) > 0:
        try:
            frame = await asyncio.wait_for(tab.recv(), timeout=left)
        except TimeoutError:
            break
        except ConnectionClosed:
            seen.closed_early = True
            break
        now = time.monotonic()
        if last is not None:
            seen.worst_gap_s = max(seen.worst_gap_s, now - last)
        last = now
        seen.frames += 1
        if isinstance(frame, bytes) and any(kind in SCENE_UPDATES for kind in message_types(frame, decompressor)):
            seen.scene_frames += 1
    if last is not None:  # a client that went quiet at the end waited that long too
        seen.worst_gap_s = max(seen.worst_gap_s, until - last)
    return seen


async def flood(tab: ClientConnection, slider: str, values: tuple[float, float], per_s: float, until: float) -> int:
    """Send slider updates at `per_s` until `until` (alternating two values); how many went."""
    sent, started = 0, time.monotonic()
    while time.monotonic() < until:
        update = GuiUpdateMessage(slider, {"value": values[sent % 2]})
        await tab.send(msgspec.msgpack.encode(update.as_serializable_dict()))
        sent += 1
        await asyncio.sleep(max(0.0, started + sent / per_s - time.monotonic()))
    return sent


async def drop_mid_frame(url: str, until: float) -> int:
    """Open a tab, send the start of a frame that never ends, cut the connection; repeat."""
    dropped = 0
    while time.monotonic() < until:
        tab = await open_tab(url)
        # A masked binary frame announcing 4,096 bytes of payload, then 10 of them.
        tab.transport.write(bytes([0x82, 0xFE]) + struct.pack(">H", 4096) + b"mask" + b"x" * 10)
        await asyncio.sleep(0.05)
        tab.transport.abort()
        dropped += 1
        await asyncio.sleep(0.2)
    return dropped


async def hold(
    url: str, clients: int, seconds: float, slider: str | None, values: tuple[float, float], flood_per_s: float
) -> dict:
    tabs = await asyncio.gather(*(open_tab(url) for _ in range(clients)))
    until = time.monotonic() + seconds
    extra: list = []
    if slider is not None and flood_per_s > 0:
        extra = [flood(await open_tab(url), slider, values, flood_per_s, until), drop_mid_frame(url, until)]
    results = await asyncio.gather(*(watch(tab, until) for tab in tabs), *extra)
    for tab in tabs:
        await tab.close()
    watched: list[Watched] = list(results[:clients])
    return {
        "clients": [asdict(seen) for seen in watched],
        "flood_sent": results[clients] if extra else 0,
        "dropped_mid_frame": results[clients + 1] if extra else 0,
    }


async def churn(url: str, cycles: int, burst: int) -> dict:
    opened = refused = 0
    statuses: dict[str, int] = {}

    async def cycle() -> None:
        nonlocal opened, refused
        try:
            tab = await open_tab(url, retry=False)
        except InvalidStatus as refusal:
            refused += 1
            code = str(refusal.response.status_code)
            statuses[code] = statuses.get(code, 0) + 1
            return
        try:
            await asyncio.wait_for(tab.recv(), timeout=OPEN_TIMEOUT_S)
            opened += 1
        finally:
            await tab.close()

    # One tab stays open throughout, as a user's would: the planner plans (it rests with no
    # tab open) and the tab says how the page kept up.
    kept, seen = await open_tab(url), Watched()
    watching = asyncio.create_task(watch(kept, time.monotonic() + 1e6, seen))
    started = time.monotonic()
    for first in range(0, cycles, burst):
        await asyncio.gather(*(cycle() for _ in range(min(burst, cycles - first))))
    seconds = time.monotonic() - started
    watching.cancel()
    await kept.close()
    return {
        "opened": opened,
        "refused": refused,
        "refused_by_status": statuses,
        "seconds": seconds,
        "kept_tab_worst_gap_s": seen.worst_gap_s,
        "kept_tab_scene_frames": seen.scene_frames,
    }


async def soak(url: str, seconds: float, slider: str, values: tuple[float, float]) -> dict:
    tab = await open_tab(url)
    until = time.monotonic() + seconds
    watched, moved = await asyncio.gather(watch(tab, until), flood(tab, slider, values, 1.0, until))
    await tab.close()
    return {"clients": [asdict(watched)], "slider_moves": moved}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("mode", choices=("hold", "churn", "soak"))
    parser.add_argument("--url", required=True, help="the page's address with its token")
    parser.add_argument("--clients", type=int, default=1)
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--cycles", type=int, default=100)
    parser.add_argument("--burst", type=int, default=1)
    parser.add_argument("--slider", help="uuid of the slider to move")
    parser.add_argument("--values", type=float, nargs=2, default=(1.0, 2.0))
    parser.add_argument("--flood-per-s", type=float, default=0.0)
    args = parser.parse_args()
    url = websocket_url(args.url)
    if args.mode == "hold":
        work = hold(url, args.clients, args.seconds, args.slider, tuple(args.values), args.flood_per_s)
    elif args.mode == "churn":
        work = churn(url, args.cycles, args.burst)
    else:
        work = soak(url, args.seconds, args.slider, tuple(args.values))
    print(json.dumps(asyncio.run(work)))


if __name__ == "__main__":
    main()
