"""``arbiter serve``: the closed loop of SPEC §7 live at 50 Hz, a page and a JSON API (SPEC §11).

One asyncio event loop (aiohttp) runs everything: the tick task steps a
:class:`~toolbox.simulate.live.Stepper` every 20 ms of wall time (more or fewer ticks per
period at another speed), and the handlers change it between ticks, so nothing needs a
lock and a session is exactly its events. Every client's WebSocket gets the newest state at
25 Hz from a sender of its own: a slow client skips states, a client that drops is
forgotten, and neither holds up the loop.

Routes: ``GET /`` the page; ``GET /api/state``, ``GET /api/world``; ``POST /api/target``,
``/api/config``, ``/api/reset``, ``/api/pause``, ``/api/step``, ``/api/speed``,
``/api/save``; ``GET /ws`` the WebSocket. A refused message gets HTTP 400 and
``{"error": ..., "field": ...}`` (413 for a body beyond
:data:`~toolbox.serve.messages.MAX_BYTES`), or on the WebSocket ``{"type": "error", ...}``;
the loop goes on.
"""

from __future__ import annotations

import asyncio
import collections
import dataclasses
import ipaddress
import json
import math
import signal
import sys
import threading
import time
from collections.abc import Callable
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from aiohttp import WSMsgType, web

from toolbox.serve.messages import MAX_BYTES, MessageError, check, gains_params, parse

__all__ = ["STREAM_EVERY", "LiveSession", "is_loopback", "make_app", "serve", "three_folder"]

#: The WebSocket stream sends every STREAM_EVERY-th period's state: 25 Hz at 50 Hz.
STREAM_EVERY = 2
#: Wake-ups kept for the loop's rate and jitter (10 s at 50 Hz).
_WINDOW = 500


def is_loopback(host: str) -> bool:
    """Whether ``host`` names this machine only (``localhost``, 127.0.0.0/8, ``::1``).

    Parameters
    ----------
    host : str
        A host name or address.

    Returns
    -------
    bool
        True for a loopback address or ``localhost``.

    Examples
    --------
    >>> is_loopback("127.0.0.1"), is_loopback("localhost"), is_loopback("0.0.0.0")
    (True, True, False)
    """
    if host.lower() in ("localhost", "localhost."):
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


def three_folder() -> Path:
    """Where the install step puts Three.js (``npm pack``, unpacked; not in git).

    Returns
    -------
    pathlib.Path
        ``toolbox/serve/vendor/three``: its ``build/three.module.min.js`` is served at
        ``/vendor/three.module.js`` when it is there.
    """
    return Path(__file__).resolve().parent / "vendor" / "three"


def _finite(values: Any, digits: int = 6) -> Any:
    """Plain floats rounded to ``digits``, None where not finite (JSON has no NaN)."""
    out = []
    for v in np.asarray(values, dtype=float).ravel().tolist():
        out.append(round(v, digits) if math.isfinite(v) else None)
    return out


class LiveSession:
    """The live loop and what the page may change in it.

    Parameters
    ----------
    scenario : str
        A shipped scenario's name to start with.
    controller : str
        A registry controller to start with.
    filter_name : str
        A registry filter to start with.
    out : pathlib.Path
        The folder ``POST /api/save`` writes sessions to.
    """

    def __init__(self, scenario: str, controller: str, filter_name: str, out: Path) -> None:
        from toolbox.avoidance import make_filter
        from toolbox.controllers import make_controller
        from toolbox.simulate.live import Stepper
        from toolbox.world import load_scenario

        self.stepper = Stepper(
            load_scenario(scenario), make_controller(controller), make_filter(filter_name)
        )
        self.source = scenario
        self.out = out
        self.paused = False
        self.speed = 1.0
        self._owed = 0.0  # ticks owed at the current speed
        self.world_version = 0
        self.wakes: collections.deque[float] = collections.deque(maxlen=_WINDOW)
        self.tick_seconds: collections.deque[float] = collections.deque(maxlen=_WINDOW)
        self.clients: dict[web.WebSocketResponse, asyncio.Event] = {}
        self.latest = ""
        self.saved = 0
        self.fault: str | None = None  # a tick that raised: the loop is paused, the page says

    # ------------------------------------------------------------------ changes

    def apply(self, kind: str, message: dict[str, Any]) -> dict[str, Any]:
        """Apply one message of ``kind`` between two ticks; what the reply says.

        Parameters
        ----------
        kind : str
            One of :data:`~toolbox.serve.messages.KINDS`.
        message : dict
            The parsed message.

        Returns
        -------
        dict
            ``{"ok": true}`` and, for ``save``, the file written.

        Raises
        ------
        MessageError
            When the message is refused; nothing has changed then.
        """
        live = self.stepper
        fields = check(kind, message, bound=live.sim.position_bound)
        if kind == "target":
            live.set_target(fields["x"], fields["y"])
        elif kind == "reset":
            live.reset()
            self.fault = None
            self.world_version += 1
        elif kind == "pause":
            self.paused = fields["paused"]
        elif kind == "speed":
            self.speed, self._owed = fields["speed"], 0.0
        elif kind == "step":
            self._tick(1)
        elif kind == "config":
            self._configure(fields)
        elif kind == "save":
            return {"ok": True, "file": str(self.save())}
        self.latest = self.state_json()
        return {"ok": True}

    def _configure(self, fields: dict[str, Any]) -> None:
        from toolbox.avoidance import make_filter
        from toolbox.controllers import CONTROLLERS, make_controller
        from toolbox.world import load_scenario

        live = self.stepper
        changes: dict[str, Any] = {}
        if fields["scenario"] is not None:
            changes["scenario"] = load_scenario(fields["scenario"])
        name = fields["controller"]
        if name is not None or fields["gains"] is not None:
            name = name or live.controller.name
            params_type = CONTROLLERS[name][1]
            current = live.controller.params[0] if name == live.controller.name else None
            params = gains_params(params_type, current, fields["gains"] or {})
            changes["controller"] = make_controller(name, params, dt=live.sim.dt)
        if fields["filter"] is not None:
            changes["avoidance"] = make_filter(fields["filter"])
        if not changes:
            return
        try:
            live.configure(**changes)
        except (ValueError, TypeError) as exc:
            raise MessageError("config", str(exc)) from None
        if "scenario" in changes or "avoidance" in changes:
            self.world_version += 1  # the world or its zones changed: the page refetches

    def save(self) -> Path:
        """Write the session so far: its arrays and its record (``arbiter rerun`` reruns it).

        Returns
        -------
        pathlib.Path
            ``OUT/session_<scenario>_<n>.npz``.
        """
        from toolbox.files import write_atomically
        from toolbox.runfile import META_KEY, run_arrays, session_meta

        live = self.stepper
        arrays: dict[str, Any] = run_arrays(live.result())
        meta = session_meta(live, source=self.source)
        arrays[META_KEY] = np.array(json.dumps(meta, sort_keys=True))
        self.saved += 1
        self.out.mkdir(parents=True, exist_ok=True)
        path = self.out / f"session_{live.initial[0].name}_{live.tick}_{self.saved}.npz"
        write_atomically(path, lambda f: np.savez_compressed(f, **arrays))
        return path

    # ------------------------------------------------------------------ the loop

    def _tick(self, n: int) -> None:
        for _ in range(n):
            t0 = time.perf_counter()
            try:
                self.stepper.step()
            except Exception as exc:  # a bug in a tick must not end the server: pause, say so
                self.paused = True
                self.fault = f"{type(exc).__name__}: {exc}"[:300]
                print(f"arbiter serve: a tick failed, paused: {self.fault}", file=sys.stderr)
                return
            self.tick_seconds.append(time.perf_counter() - t0)

    def period(self, now: float) -> None:
        """One period of the loop (every ``dt`` of wall time): the ticks owed at its speed.

        Parameters
        ----------
        now : float
            The event loop's time of the wake-up [s].
        """
        self.wakes.append(now)
        if self.paused:
            return
        self._owed += self.speed
        n = int(self._owed)
        self._owed -= n
        self._tick(n)

    def loop_stats(self) -> dict[str, Any]:
        """The loop's measured rate and jitter over the last wake-ups.

        Returns
        -------
        dict
            ``rate_hz`` (periods per second), ``jitter_ms`` (standard deviation of the
            periods), ``p99_ms`` (99th percentile of a period's distance from ``dt``),
            ``late_ms`` (the longest period less ``dt``), ``tick_ms`` (mean compute time of a
            tick), ``clients`` (WebSockets connected).
        """
        wakes = np.array(self.wakes)
        out: dict[str, Any] = {"clients": len(self.clients)}
        if wakes.size >= 3:
            gaps = np.diff(wakes)
            out["rate_hz"] = round(float(1.0 / gaps.mean()), 3)
            out["jitter_ms"] = round(float(gaps.std() * 1e3), 3)
            out["late_ms"] = round(float((gaps.max() - self.stepper.sim.dt) * 1e3), 3)
            error = np.abs(gaps - self.stepper.sim.dt)
            out["p99_ms"] = round(float(np.percentile(error, 99) * 1e3), 3)
        if self.tick_seconds:
            out["tick_ms"] = round(float(np.mean(self.tick_seconds) * 1e3), 3)
        return out

    def state(self) -> dict[str, Any]:
        """What ``GET /api/state`` answers (SPEC §11) and the WebSocket streams.

        Returns
        -------
        dict
            ``t`` [s] and ``tick``; ``robots``: each robot's ``x``, ``y``, ``theta``, ``v``,
            ``omega``; ``command``: the last tick's ``raw``, ``filtered`` and ``applied``
            ``[v, ω]``; ``target``; ``errors``: SPEC (7)-(8)'s ``distance`` [m] and
            ``heading`` error [rad] to it; ``scenario``, ``controller``, ``filter``, ``gains``;
            ``outcome``; ``paused``, ``speed``; ``scan`` (``pose`` and ``ranges``, None for
            unknown); ``world`` (bumped when ``GET /api/world`` changes); ``loop``;
            ``fault``: None, or the error of a tick that raised (the loop is paused then).
        """
        from toolbox.geometry import tracking_errors

        live = self.stepper
        x = _finite(live.state)
        last = live.last
        distance, heading = tracking_errors(live.state[None], live.target[None])
        scan = live.scan
        config = live.config()
        return {
            "type": "state",
            "t": round(live.tick * live.sim.dt, 6),
            "tick": live.tick,
            "robots": [dict(zip(("x", "y", "theta", "v", "omega"), x, strict=True))],
            "command": {
                "raw": _finite(last[1]),
                "filtered": _finite(last[2]),
                "applied": _finite(last[3]),
            },
            "target": _finite(live.target),
            "errors": {"distance": _finite(distance)[0], "heading": _finite(heading)[0]},
            "scenario": config["scenario"],
            "controller": config["controller"],
            "filter": config["filter"],
            "gains": config["gains"],
            "outcome": live.outcome,
            "paused": self.paused,
            "speed": self.speed,
            "scan": None
            if scan is None
            else {"pose": _finite(scan.poses[0]), "ranges": _finite(scan.ranges[0], 4)},
            "world": self.world_version,
            "loop": self.loop_stats(),
            "fault": self.fault,
        }

    def state_json(self) -> str:
        """:meth:`state` as JSON text.

        Returns
        -------
        str
            The JSON.
        """
        return json.dumps(self.state(), allow_nan=False, separators=(",", ":"))

    def world(self) -> dict[str, Any]:
        """What ``GET /api/world`` answers: the world, the robot and the choices of the page.

        Returns
        -------
        dict
            ``version``, ``scenario``, ``obstacles`` (rows ``[x, y, r]``), ``zones`` (the
            filter's, or SPEC's), ``path``, ``start``, ``goal``, ``bounds``, ``robot_radius``,
            ``lidar`` (``angles``, ``range_max``), ``dt``, ``three`` (whether Three.js is
            installed for the 3-D view) and ``choices``: the scenarios,
            the filters, and per controller its gains with their ranges (``lo``, ``hi``,
            ``value``, ``unit``) where its parameter class declares one.
        """
        from toolbox.avoidance import FILTERS
        from toolbox.controllers import CONTROLLERS
        from toolbox.params import ZoneParams
        from toolbox.world import scenario_names

        live = self.stepper
        s = live.scenario
        zones = getattr(getattr(live.avoidance, "params", None), "zones", None) or ZoneParams()
        pts = [s.start[None, :2], s.final_point[None]]
        if s.path is not None:
            pts.append(s.path)
        if s.obstacles.size:
            o = s.obstacles
            pts += [o[:, :2] + o[:, 2:3], o[:, :2] - o[:, 2:3]]
        allp = np.concatenate(pts)
        lo, hi = allp.min(axis=0) - 1.0, allp.max(axis=0) + 1.0
        gains: dict[str, Any] = {}
        for name, (_, params_type) in CONTROLLERS.items():
            default = params_type()
            current = live.controller.params[0] if name == live.controller.name else default
            fields = {}
            for f in dataclasses.fields(params_type):  # type: ignore[arg-type]
                lo_f, hi_f = f.metadata.get("lo"), f.metadata.get("hi")
                value = getattr(current, f.name)
                if lo_f is None or hi_f is None or not isinstance(value, float):
                    continue
                fields[f.name] = {
                    "lo": lo_f,
                    "hi": hi_f,
                    "value": value,
                    "unit": f.metadata["unit"],
                }
            gains[name] = fields
        return {
            "version": self.world_version,
            "scenario": s.name,
            "obstacles": s.obstacles.tolist(),
            "zones": {k: getattr(zones, k) for k in ("r_det", "r_warn", "r_crit")},
            "path": None if s.path is None else s.path.tolist(),
            "start": s.start.tolist(),
            "goal": s.final_point.tolist(),
            "bounds": [float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])],
            "robot_radius": live.robot.robot_radius,
            "lidar": {"angles": live.lidar.angles.tolist(), "range_max": live.lidar.range_max},
            "dt": live.sim.dt,
            "three": (three_folder() / "build" / "three.module.min.js").is_file(),
            "choices": {
                "scenarios": scenario_names(),
                "controllers": list(CONTROLLERS),
                "filters": list(FILTERS),
                "gains": gains,
            },
        }

    async def run(self) -> None:
        """The tick task: a period every ``dt`` of wall time, the stream every other one."""
        loop = asyncio.get_running_loop()
        dt = self.stepper.sim.dt
        due = loop.time()
        n = 0
        while True:
            self.period(loop.time())
            n += 1
            if n % STREAM_EVERY == 0:
                self.latest = self.state_json()
                for ready in self.clients.values():
                    ready.set()
            due += dt
            delay = due - loop.time()
            if delay < -dt:  # fell behind (a compile, a slow tick): start again from now
                due, delay = loop.time(), 0.0
            await asyncio.sleep(max(delay, 0.0))


# ---------------------------------------------------------------------- the web app


def _error(status: int, exc: MessageError) -> web.Response:
    return web.json_response({"error": str(exc), "field": exc.field}, status=status)


def _same_origin(request: web.Request) -> bool:
    """A browser's request from another site's page is refused (CSRF, DNS rebinding).

    The ``Origin`` header, when sent, must name this server as the ``Host`` header does,
    and on a loopback server the ``Host`` itself must be a loopback name.
    """
    host = request.host
    name = host.rsplit(":", 1)[0] if not host.endswith("]") else host
    if request.app["loopback"] and not is_loopback(name):
        return False
    origin = request.headers.get("Origin")
    if origin is None:
        return True
    return origin in (f"http://{host}", f"https://{host}")


def make_app(session: LiveSession, *, loopback: bool = True) -> web.Application:
    """The aiohttp application of a live session: the page, the API and the WebSocket.

    Parameters
    ----------
    session : LiveSession
        The loop it serves.
    loopback : bool
        Whether the server listens on loopback only (then a ``Host`` header that is not a
        loopback name is refused: a guard against DNS rebinding).

    Returns
    -------
    aiohttp.web.Application
        Its routes as the module's docstring lists; the tick task starts with it.
    """

    @web.middleware
    async def guard(request: web.Request, handler: Any) -> web.StreamResponse:
        # Every route: a page of another site may not drive the loop through the browser.
        if not _same_origin(request):
            return _error(403, MessageError("origin", "a request from another site's page"))
        return await handler(request)

    app = web.Application(client_max_size=MAX_BYTES, middlewares=[guard])
    app["loopback"] = loopback
    static = resources.files("toolbox.serve").joinpath("static")
    replay = resources.files("toolbox.replay")

    def asset(folder: Any, name: str, content_type: str) -> Callable[..., Any]:
        async def handler(request: web.Request) -> web.Response:
            text = folder.joinpath(name).read_text(encoding="utf-8")
            return web.Response(text=text, content_type=content_type)

        return handler

    async def three(request: web.Request) -> web.StreamResponse:
        path = three_folder() / "build" / "three.module.min.js"
        if not path.is_file():
            return web.json_response(
                {"error": "Three.js is not installed (make install fetches it with npm)"},
                status=404,
            )
        return web.FileResponse(path, headers={"Content-Type": "text/javascript"})

    async def get_state(request: web.Request) -> web.Response:
        return web.json_response(session.state())

    async def get_world(request: web.Request) -> web.Response:
        return web.json_response(session.world())

    def post(kind: str) -> Callable[..., Any]:
        async def handler(request: web.Request) -> web.Response:
            try:
                body = await request.read()
            except web.HTTPRequestEntityTooLarge:
                return _error(413, MessageError("body", f"larger than {MAX_BYTES} bytes"))
            try:
                message = parse(body) if body.strip() else {}
                return web.json_response(session.apply(kind, message))
            except MessageError as exc:
                return _error(400, exc)

        return handler

    async def websocket(request: web.Request) -> web.StreamResponse:
        ws = web.WebSocketResponse(max_msg_size=4 * MAX_BYTES, heartbeat=None)
        await ws.prepare(request)
        ready = asyncio.Event()
        session.clients[ws] = ready

        async def sender() -> None:
            # The newest state whenever this client is ready for one: a slow client skips.
            try:
                while not ws.closed:
                    await ready.wait()
                    ready.clear()
                    await ws.send_str(session.latest or session.state_json())
            except (ConnectionError, RuntimeError, asyncio.CancelledError):
                pass

        task = asyncio.create_task(sender())
        ready.set()
        try:
            async for msg in ws:
                if msg.type is not WSMsgType.TEXT:
                    await ws.send_json({"type": "error", "field": "body", "error": "text only"})
                    continue
                try:
                    message = parse(msg.data)
                    kind = message.get("type")
                    if not isinstance(kind, str):
                        raise MessageError("type", f"must be a message kind, got {kind!r}"[:120])
                    reply = session.apply(kind, message)
                    await ws.send_json({"type": "ok", "of": kind, **reply})
                except MessageError as exc:
                    await ws.send_json({"type": "error", "field": exc.field, "error": str(exc)})
        except (ConnectionError, RuntimeError):
            pass
        finally:
            session.clients.pop(ws, None)
            task.cancel()
        return ws

    async def start_loop(app: web.Application) -> Any:
        task = asyncio.create_task(session.run())
        yield
        task.cancel()
        for ws in list(session.clients):
            await ws.close()

    app.cleanup_ctx.append(start_loop)
    app.router.add_get("/", asset(static, "index.html", "text/html"))
    app.router.add_get("/static/live.js", asset(static, "live.js", "text/javascript"))
    app.router.add_get("/static/live.css", asset(static, "live.css", "text/css"))
    app.router.add_get("/static/draw.js", asset(replay, "draw.js", "text/javascript"))
    app.router.add_get("/vendor/three.module.js", three)
    app.router.add_get("/api/state", get_state)
    app.router.add_get("/api/world", get_world)
    for kind in ("target", "config", "reset", "pause", "step", "speed", "save"):
        app.router.add_post(f"/api/{kind}", post(kind))
    app.router.add_get("/ws", websocket)
    return app


async def _serve(
    session: LiveSession, host: str, port: int, announce: Callable[[str], None]
) -> int:
    app = make_app(session, loopback=is_loopback(host))
    runner = web.AppRunner(app, access_log=None, handle_signals=False)
    await runner.setup()
    site = web.TCPSite(runner, host, port)
    await site.start()
    server: Any = site._server  # an asyncio.Server: its sockets say the port picked
    bound = server.sockets[0].getsockname() if server is not None and server.sockets else None
    # Ctrl-C and SIGTERM stop the loop between two callbacks (not inside a socket write):
    # the connections are closed and the runner cleaned up before serve() returns.
    stopped: asyncio.Future[int] = asyncio.get_running_loop().create_future()
    loop = asyncio.get_running_loop()

    def stop(signum: int) -> None:
        if not stopped.done():
            stopped.set_result(signum)

    # Signal handlers exist only in the main thread, and not on Windows' event loops.
    handles = sys.platform != "win32" and threading.current_thread() is threading.main_thread()
    for signum in (signal.SIGINT, signal.SIGTERM) if handles else ():
        loop.add_signal_handler(signum, stop, signum)
    shown = f"[{host}]" if ":" in host else host
    announce(f"http://{shown}:{bound[1] if bound else port}/")
    try:
        return await stopped
    finally:
        for signum in (signal.SIGINT, signal.SIGTERM) if handles else ():
            loop.remove_signal_handler(signum)
        await runner.cleanup()


def serve(
    session: LiveSession, host: str, port: int, announce: Callable[[str], None] = print
) -> int:
    """Serve ``session`` until interrupted; ``announce`` is handed the page's URL first.

    Parameters
    ----------
    session : LiveSession
        The loop.
    host : str
        The address to listen on.
    port : int
        The port; 0 picks a free one (the URL says which).
    announce : callable
        Called once with the page's URL when the server listens.

    Returns
    -------
    int
        The signal that stopped it (``signal.SIGINT`` or ``signal.SIGTERM``).
    """
    previous = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        return asyncio.run(_serve(session, host, port, announce))
    finally:
        for signum, handler in previous.items():  # asyncio leaves them at the default
            if handler is not None:
                signal.signal(signum, handler)
