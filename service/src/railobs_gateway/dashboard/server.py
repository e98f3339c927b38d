"""The dashboard's web server: one page, its static files and a WebSocket, on aiohttp.

aiohttp is one well-kept package that is the HTTP server, the WebSocket and the event loop's
glue at once; Starlette would need uvicorn and a WebSocket library beside it for the same.

Time is cut into slots of ``interval_s``; the server takes :meth:`Fleet.flush` once a slot
(never twice, however late the loop runs: :func:`next_slot`), encodes it once and hands it to
each browser's queue, so no estimate gets more than ``ceil(points_per_s)`` points in any
second of slots. A queue holds ``BROWSER_QUEUE`` frames; a browser that does not
keep up loses the frames that find its queue full, and the drops are counted and shown, so
a stalled page costs the others and the Zenoh subscriber nothing.

The WebSocket's messages (JSON):

- ``hello``: ``window_s``, ``interval_s``, ``points_per_s`` (the most points an estimate
  gets in any second of slots), ``window_points``, and the ``families`` of estimates a plot
  each (:mod:`railobs.families`) with the ``lower_bounds`` drawn dashed;
- ``history``: on connecting, every gateway's windows (:meth:`Fleet.history`);
- ``frame``: each slot, what changed (:meth:`Fleet.flush`), its ``slot`` number and
  ``browser_drops``.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import time
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import msgspec
from aiohttp import WSMsgType, web

from railobs.families import FAMILIES, LOWER_BOUNDS
from railobs_gateway.dashboard.fleet import WINDOW_POINTS, Fleet

BROWSER_QUEUE = 16
"""Frames waiting for one browser: 0.8 s at the default 20 a second."""
HEARTBEAT_S = 10.0
"""A browser that answers no ping for this long is closed."""
STATIC = Path(str(resources.files("railobs_gateway.dashboard") / "static"))
_ENCODER = msgspec.json.Encoder()


@dataclass(eq=False)
class Browser:
    """One open page: the frames waiting for it and those it lost."""

    queue: asyncio.Queue[bytes] = field(default_factory=lambda: asyncio.Queue(BROWSER_QUEUE))
    dropped: int = 0


class Dashboard:
    """The page, the WebSocket and the broadcast of :class:`Fleet`'s frames."""

    def __init__(self, window_s: float) -> None:
        self.window_s = window_s
        self.interval_s = window_s / WINDOW_POINTS
        self.fleet = Fleet()
        self.browsers: set[Browser] = set()
        self.browser_drops = 0
        self.frames_sent = 0

    def hello(self) -> dict[str, Any]:
        return {
            "type": "hello",
            "window_s": self.window_s,
            "interval_s": self.interval_s,
            "points_per_s": math.ceil(round(1.0 / self.interval_s, 9)),
            "window_points": WINDOW_POINTS,
            "families": [
                {"title": f.title, "prefixes": f.prefixes, "suffixes": f.suffixes} for f in FAMILIES
            ],
            "lower_bounds": LOWER_BOUNDS,
        }

    def app(self) -> web.Application:
        app = web.Application()
        app.router.add_get("/", self._page)
        app.router.add_get("/ws", self._websocket)
        app.router.add_get("/state.json", self._state)
        app.router.add_get("/favicon.ico", self._no_icon)
        app.router.add_static("/static", STATIC)
        return app

    async def _page(self, request: web.Request) -> web.FileResponse:
        return web.FileResponse(STATIC / "index.html")

    async def _no_icon(self, request: web.Request) -> web.Response:
        return web.Response(status=204)

    async def _state(self, request: web.Request) -> web.Response:
        """The windows as a new page would get them, for a script or ``curl``."""
        state = self.fleet.history(time.monotonic())
        return web.json_response(state, dumps=lambda o: _ENCODER.encode(o).decode())

    async def _websocket(self, request: web.Request) -> web.WebSocketResponse:
        socket = web.WebSocketResponse(heartbeat=HEARTBEAT_S)
        await socket.prepare(request)
        browser = Browser()
        # History and registration with no await between: the next flush goes to the queue.
        history = _ENCODER.encode(self.fleet.history(time.monotonic()))
        self.browsers.add(browser)
        sender = asyncio.create_task(self._send(socket, browser, history))
        try:
            async for message in socket:  # the page sends nothing; this sees it close
                if message.type == WSMsgType.ERROR:
                    break
        finally:
            self.browsers.discard(browser)
            sender.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await sender
        return socket

    async def _send(self, socket: web.WebSocketResponse, browser: Browser, history: bytes) -> None:
        with contextlib.suppress(ConnectionError):
            await socket.send_bytes(_ENCODER.encode(self.hello()))
            await socket.send_bytes(history)
            while True:
                await socket.send_bytes(await browser.queue.get())

    def broadcast(self, slot: int) -> None:
        """Slot ``slot``'s frame to every browser; one whose queue is full loses it, counted."""
        frame = self.fleet.flush(time.monotonic())
        frame["slot"] = slot
        frame["browser_drops"] = self.browser_drops
        encoded = _ENCODER.encode(frame)
        self.frames_sent += 1
        for browser in self.browsers:
            try:
                browser.queue.put_nowait(encoded)
            except asyncio.QueueFull:
                browser.dropped += 1
                self.browser_drops += 1

    async def broadcast_forever(self) -> None:
        """:meth:`broadcast` once a slot, at or after its start, on a schedule that does not
        drift."""
        start_s, slot = time.monotonic(), 0
        while True:
            slot = next_slot(slot, time.monotonic() - start_s, self.interval_s)
            await asyncio.sleep(max(0.0, start_s + slot * self.interval_s - time.monotonic()))
            self.broadcast(slot)


def next_slot(slot: int, elapsed_s: float, interval_s: float) -> int:
    """The slot after ``slot``, or, when the loop is later than that, the one running now:
    slots a late loop missed are skipped, never sent in a burst."""
    return max(slot + 1, math.floor(elapsed_s / interval_s))
