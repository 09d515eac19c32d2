"""The dashboard's web server: the page, its state pushed ten times a second, the controls.

An aiohttp application on its own thread and event loop, so nothing it does (a slow client,
a burst of requests, a client that vanishes) can hold the run's planner up. The page and every
asset it uses come from the package (``alligatr/dashboard/static``): nothing is fetched from
the internet. The state reaches the page as server-sent events (``/api/events``), one whole
frame each time, so a frame dropped for a slow client loses nothing the next one does not
carry; each client has a queue of :data:`CLIENT_QUEUE` frames, the oldest dropped (and counted)
when it is full.

Bound to a loopback address, anyone on the machine may use the controls. Bound to any other
address, the read-only view stays open but every control needs the token printed at start
(``Authorization: Bearer TOKEN``; the page asks for it once). Every control is a JSON POST (a
page on another site cannot send one without the browser asking first, which this server
never allows), and ``abort`` needs ``"confirm": true``.

============================  ================================================================
``GET /``                     the page
``GET /static/NAME``          its script and style
``GET /api/layout``           what does not change: the field, the phases, the diagram, the mode
``GET /api/frame``            the latest frame (a live flight) or frame ``?i=N`` (a recorded one)
``GET /api/events``           server-sent events: a frame ten times a second (live flights)
``GET /api/timeline``         a recorded flight's ticks: time and phase of each frame
``POST /api/command``         ``{"command": "hover"}``: through the run's operator inbox, as
                              the terminal's and the ground station's commands go
============================  ================================================================
"""

from __future__ import annotations

import asyncio
import contextlib
import hmac
import ipaddress
import secrets
import threading
from collections.abc import Callable, Sequence
from importlib import resources
from typing import Any
from urllib.parse import urlsplit

import orjson

from alligatr.dashboard.board import Board
from alligatr.errors import AlligatrError, describe_exception
from alligatr.flightdata.writer import encode_record

__all__ = ["CLIENT_QUEUE", "MAX_CLIENTS", "PUSH_HZ", "DashboardError", "DashboardServer",
           "is_loopback", "parse_address"]

#: Frames pushed to each client per second.
PUSH_HZ = 10.0
#: Frames waiting for a client at most; the oldest is dropped for a newer one.
CLIENT_QUEUE = 4
#: Clients of the event stream at once, at most (more get 503).
MAX_CLIENTS = 64
#: How long a control waits for the run to carry it out before answering "queued".
REPLY_TIMEOUT_S = 10.0
#: The files the page is made of, with their content types.
STATIC = {"app.js": "text/javascript", "style.css": "text/css", "index.html": "text/html"}


class DashboardError(AlligatrError):
    """The dashboard cannot serve: a bad address, a port in use."""


def parse_address(text: str) -> tuple[str, int]:
    """``[HOST:]PORT`` (``8080``, ``0.0.0.0:8080``, ``[::1]:8080``) as (host, port).

    Raises:
        DashboardError: Not an address (the message says what one looks like).
    """
    host, sep, port_text = text.rpartition(":")
    if not sep:
        host, port_text = "127.0.0.1", text
    host = host.strip("[]") or "127.0.0.1"
    try:
        port = int(port_text)
    except ValueError:
        raise DashboardError(f"{text!r} is not [HOST:]PORT (such as 8080 or "
                             "0.0.0.0:8080)") from None
    if not 0 <= port <= 65535:
        raise DashboardError(f"{text!r}: the port must be from 0 to 65535")
    return host, port


def is_loopback(host: str) -> bool:
    """Whether ``host`` is only reachable from this machine."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


class _Client:
    """One event-stream client: its frames waiting, and what it missed."""

    def __init__(self) -> None:
        self.queue: asyncio.Queue[bytes] = asyncio.Queue(CLIENT_QUEUE)
        self.dropped = 0

    def offer(self, data: bytes) -> None:
        if self.queue.full():
            with contextlib.suppress(asyncio.QueueEmpty):
                self.queue.get_nowait()
            self.dropped += 1
        self.queue.put_nowait(data)


class DashboardServer:
    """Serves a flight's dashboard on its own thread.

    Live: give ``feed`` (a :class:`~.feed.LiveFeed` among the run's observers) and ``board``;
    the server takes the feed's records into the board and pushes frames; set :attr:`inbox`
    to the run's operator inbox once the run is built, and the page's commands go there.
    Recorded: give ``frames`` (one per tick, as :meth:`.Board.frame` made them) and no feed.

    Args:
        layout: What does not change (:func:`.board.layout`).
        board: The board the feed's records go into (live).
        feed: The run's feed (live).
        frames: A recorded flight's frames, in order.
        host, port: Where to listen (port 0: any free port).
        token: The controls' token; None makes one when the address is not loopback.
    """

    def __init__(self, layout: dict[str, Any], *, board: Board | None = None,
                 feed: Any = None, frames: Sequence[dict[str, Any]] | None = None,
                 host: str = "127.0.0.1", port: int = 8080, token: str | None = None) -> None:
        self.layout = layout
        self.board = board
        self.feed = feed
        self.inbox: Any = None  # the run's operator inbox, once the run is built
        self._frames = [orjson.dumps(f, option=orjson.OPT_SERIALIZE_NUMPY)
                        for f in frames or ()]
        self._timeline = orjson.dumps([{"time_s": f["time_s"], "phase": f["phase"]}
                                       for f in frames or ()])
        self.host, self.port = host, port
        self.token = token if token is not None else (
            None if is_loopback(host) else secrets.token_urlsafe(16))
        self._clients: set[_Client] = set()
        self._latest = b"{}"
        self._loop: asyncio.AbstractEventLoop | None = None
        self._thread: threading.Thread | None = None
        self._runner: Any = None
        self._started = threading.Event()
        self._start_error: BaseException | None = None
        self._stop: asyncio.Event | None = None
        self.pushed = 0  # frames made and offered to the clients
        self.commands = 0
        self.errors = 0  # frames the board could not make

    @property
    def live(self) -> bool:
        """A running flight's dashboard (else a recorded one's)."""
        return self.feed is not None

    @property
    def url(self) -> str:
        """The page's address."""
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"http://{host}:{self.port}/"

    @property
    def dropped_frames(self) -> int:
        """Frames dropped for clients that read too slowly, over every client so far."""
        return self._dropped_gone + sum(c.dropped for c in self._clients)

    _dropped_gone = 0

    # -- start and stop (the caller's thread)

    def start(self) -> None:
        """Listen, on a thread of its own; return once listening.

        Raises:
            DashboardError: The address cannot be bound (in use, not this machine's).
        """
        self._thread = threading.Thread(target=self._main, name="dashboard", daemon=True)
        self._thread.start()
        if not self._started.wait(30.0):
            self._start_error = TimeoutError("the server did not start within 30 s")
        if self._start_error is not None:
            exc = self._start_error
            reason = getattr(exc, "strerror", None) or str(exc)
            raise DashboardError(f"cannot listen on {self.host}:{self.port}: {reason}")

    def stop(self, *, flush: bool = True) -> None:
        """Push the last frame (``flush``), close every client and stop the thread."""
        loop, stop = self._loop, self._stop
        if loop is not None and stop is not None and loop.is_running():
            try:
                if flush and self.live:  # a last frame it cannot make is not the run's end
                    with contextlib.suppress(Exception):
                        asyncio.run_coroutine_threadsafe(self._flush(), loop).result(5.0)
            finally:
                with contextlib.suppress(RuntimeError):  # (the loop closed meanwhile)
                    loop.call_soon_threadsafe(stop.set)
        if self._thread is not None:
            self._thread.join(10.0)

    # -- the server's thread

    def _main(self) -> None:
        loop = asyncio.new_event_loop()
        self._loop = loop
        try:
            loop.run_until_complete(self._serve())
        except Exception as exc:  # never a thread dying silently with start() waiting on it
            if not self._started.is_set():
                self._start_error = exc
        finally:
            self._started.set()
            with contextlib.suppress(Exception):
                loop.run_until_complete(loop.shutdown_asyncgens())
            loop.close()

    async def _serve(self) -> None:
        from aiohttp import web

        self._stop = asyncio.Event()
        @web.middleware
        async def only_here(request: Any, handler: Any) -> Any:
            return await self._only_here(request, handler)

        app = web.Application(client_max_size=64 * 1024, middlewares=[only_here])
        app.add_routes([
            web.get("/", self._page), web.get("/static/{name}", self._static),
            web.get("/api/layout", self._layout), web.get("/api/frame", self._frame),
            web.get("/api/events", self._events), web.get("/api/timeline", self._timeline_get),
            web.post("/api/command", self._command),
            web.get("/favicon.ico", self._no_icon),
        ])
        runner = web.AppRunner(app, handle_signals=False, access_log=None,
                               shutdown_timeout=1.0)
        await runner.setup()
        site = web.TCPSite(runner, self.host, self.port)
        try:
            await site.start()
        except Exception as exc:  # in use, not this machine's, a name IDNA cannot encode
            self._start_error = exc
            await runner.cleanup()
            self._started.set()
            return
        self._runner = runner
        for address in runner.addresses:  # the port bound (port 0: the one given)
            self.port = int(address[1])
            break
        self._started.set()
        pump = asyncio.ensure_future(self._pump()) if self.live else None
        await self._stop.wait()
        if pump is not None:
            pump.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await pump
        for client in list(self._clients):
            client.offer(b"")  # the end of its stream
        await runner.cleanup()

    async def _pump(self) -> None:
        """Take the feed's records into the board, and push a frame to every client."""
        period = 1.0 / PUSH_HZ
        while True:
            try:
                self._take()
            except Exception as exc:  # a frame the board cannot make: told, and on it goes
                self.errors += 1
                if self.board is not None and self.errors == 1:
                    self.board.event(self.board.time_s, "fault",
                                     f"dashboard: {describe_exception(exc)}")
            await asyncio.sleep(period)

    def _take(self) -> None:
        board, feed = self.board, self.feed
        assert board is not None
        for topic, _, data in feed.take():
            try:
                plain = orjson.loads(encode_record(data))  # as the flight file holds it
                board.apply(topic, plain)
            except Exception as exc:  # a record the board cannot read: told, never a crash
                board.event(board.time_s, "fault", f"dashboard: {topic}: {exc}")
        board.dropped = feed.dropped
        frame = board.frame()
        frame["clients"] = len(self._clients)
        frame["dropped_frames"] = self.dropped_frames
        self._latest = orjson.dumps(frame, option=orjson.OPT_SERIALIZE_NUMPY)
        message = b"data: " + self._latest + b"\n\n"
        for client in self._clients:
            client.offer(message)
        self.pushed += 1

    async def _flush(self) -> None:
        self._take()

    # -- the routes

    async def _only_here(self, request: Any, handler: Any) -> Any:
        """Every request, first: on loopback, only a host name that is this machine's."""
        from aiohttp import web

        if self.token is None and not _local_name(request.host):
            # served to this machine only: a name that is not this machine's is a web page's
            # trick (DNS rebinding), not an operator
            return web.json_response(
                {"accepted": False, "outcome": f"the host {request.host!r} is not this "
                 "machine: open the dashboard at the address the run printed"}, status=403)
        return await handler(request)

    async def _page(self, request: Any) -> Any:
        return self._asset("index.html")

    async def _no_icon(self, request: Any) -> Any:
        from aiohttp import web

        return web.Response(status=204)

    async def _static(self, request: Any) -> Any:
        from aiohttp import web

        name = request.match_info["name"]
        if name not in STATIC or name == "index.html":
            raise web.HTTPNotFound(text=f"no such file: {name}")
        return self._asset(name)

    def _asset(self, name: str) -> Any:
        from aiohttp import web

        data = resources.files("alligatr.dashboard").joinpath("static").joinpath(name).read_bytes()
        return web.Response(body=data, content_type=STATIC[name], charset="utf-8",
                            headers={"Cache-Control": "no-cache"})

    async def _layout(self, request: Any) -> Any:
        from aiohttp import web

        body = dict(self.layout)
        body["mode"] = "live" if self.live else "recorded"
        body["controls"] = self.live
        body["token_required"] = self.token is not None
        body["frames"] = len(self._frames)
        return web.json_response(body, dumps=lambda o: orjson.dumps(o).decode())

    async def _frame(self, request: Any) -> Any:
        from aiohttp import web

        if self.live:
            return web.Response(body=self._latest, content_type="application/json")
        text = request.query.get("i", "0")
        try:
            i = int(text)
        except ValueError:
            raise web.HTTPBadRequest(text=f"i={text!r}: expected a frame number") from None
        if not 0 <= i < len(self._frames):
            raise web.HTTPBadRequest(text=f"i={i}: the flight has frames 0 to "
                                     f"{len(self._frames) - 1}")
        return web.Response(body=self._frames[i], content_type="application/json")

    async def _timeline_get(self, request: Any) -> Any:
        from aiohttp import web

        return web.Response(body=self._timeline, content_type="application/json")

    async def _events(self, request: Any) -> Any:
        from aiohttp import web

        if not self.live:
            raise web.HTTPNotFound(text="a recorded flight has no live events: read "
                                   "/api/frame?i=N")
        if len(self._clients) >= MAX_CLIENTS:
            raise web.HTTPServiceUnavailable(text=f"{MAX_CLIENTS} clients already")
        response = web.StreamResponse(headers={"Content-Type": "text/event-stream",
                                               "Cache-Control": "no-cache"})
        await response.prepare(request)
        client = _Client()
        self._clients.add(client)
        try:
            await response.write(b"retry: 1000\n\ndata: " + self._latest + b"\n\n")
            while True:
                data = await client.queue.get()
                if not data:
                    break
                await response.write(data)
        except ConnectionError:  # the client went away
            pass
        finally:
            self._clients.discard(client)
            self._dropped_gone += client.dropped
        return response

    async def _command(self, request: Any) -> Any:
        from aiohttp import web

        from alligatr.operator import COMMANDS, Request

        def refuse(status: Callable[..., Any], why: str) -> Any:
            return status(text=orjson.dumps({"accepted": False, "outcome": why}).decode(),
                          content_type="application/json")

        if not self.live:
            return refuse(web.HTTPConflict, "a recorded flight takes no commands")
        origin = request.headers.get("Origin")
        if origin is not None and urlsplit(origin).netloc != request.host:
            return refuse(web.HTTPForbidden, f"a page from {origin} may not command this "
                          "run: use the dashboard's own page")
        if self.token is not None:
            given = request.headers.get("Authorization", "")
            if not hmac.compare_digest(given.encode("utf-8", "surrogateescape"),
                                       f"Bearer {self.token}".encode()):
                return refuse(web.HTTPUnauthorized, "this dashboard is open to the network: "
                              "the controls need the token printed when the run started")
        if request.content_type != "application/json":
            return refuse(web.HTTPUnsupportedMediaType,
                          "send the command as JSON (Content-Type: application/json)")
        try:
            body = orjson.loads(await request.read())
        except orjson.JSONDecodeError as exc:
            return refuse(web.HTTPBadRequest, f"the body is not JSON: {exc}")
        if not isinstance(body, dict) or not isinstance(body.get("command"), str):
            return refuse(web.HTTPBadRequest, 'expected {"command": NAME}')
        name = body["command"]
        if name not in COMMANDS:
            return refuse(web.HTTPBadRequest, f"unknown command {name!r}: the commands are "
                          + ", ".join(COMMANDS))
        if name == "abort" and body.get("confirm") is not True:
            return refuse(web.HTTPBadRequest, 'abort ends the mission: send "confirm": true')
        inbox, board = self.inbox, self.board
        if inbox is None or (board is not None and board.ended is not None):
            return refuse(web.HTTPConflict, "the run has ended" if inbox is not None
                          else "the run has not started")
        loop = asyncio.get_running_loop()
        reply: asyncio.Future[tuple[bool, str]] = loop.create_future()

        def answer(accepted: bool, outcome: str) -> None:  # the run's thread
            def settle() -> None:
                if not reply.done():
                    reply.set_result((accepted, outcome))
            loop.call_soon_threadsafe(settle)

        peer = request.remote or "?"
        self.commands += 1
        inbox.put(Request(name, f"dashboard {peer}", reply=answer))
        try:
            accepted, outcome = await asyncio.wait_for(reply, REPLY_TIMEOUT_S)
        except asyncio.TimeoutError:
            return web.json_response({"accepted": None, "outcome": "queued: the run has not "
                                      "carried it out yet"}, status=202)
        return web.json_response({"accepted": accepted, "outcome": outcome})


def _local_name(host: str) -> bool:
    """Whether a request's ``Host`` names this machine (loopback, by number or name)."""
    name = urlsplit(f"//{host}").hostname or ""
    return is_loopback(name)
