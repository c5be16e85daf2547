"""The station's web server: Starlette app on uvicorn, beside the loop, thin.

It only translates: the loop's state stream -> each browser's socket (one bounded latest-wins
subscription per client, throttled to ``STATE_HZ``; map and matcher grids when new, at most
``MAP_HZ``), and checked browser messages -> the panel command source. Access (``TokenGate``): a
random token in the printed URL, then a cookie; every page, file and socket without it gets 403.
One controlling browser at a time (``take_control``); the others watch, and may only press STOP (an
e-stop is for everyone, as on a teach pendant). ``RunHistory`` (an inline observer of the stream)
keeps the trail from the run's start, the loop closures and the lidar mode outcomes, so a page
opened late shows the whole run.

Why this stack: Starlette and uvicorn are the well-kept ASGI pair under FastAPI (HTTP, cookies,
static files, websockets via the ``websockets`` library), so no HTTP or websocket framing is
written here; the page is static files shipped in the package (the station may have no internet).
"""

from __future__ import annotations

import asyncio
import hmac
import secrets
import socket
import threading
import time
from collections import Counter
from dataclasses import dataclass, field
from http.cookies import SimpleCookie
from pathlib import Path
from typing import Any
from urllib.parse import parse_qs

import anyio.to_thread
import uvicorn
from starlette.applications import Starlette
from starlette.responses import FileResponse, PlainTextResponse, RedirectResponse, Response
from starlette.routing import Mount, Route, WebSocketRoute
from starlette.staticfiles import StaticFiles
from starlette.websockets import WebSocket, WebSocketDisconnect

from slam.map_io import write_map
from spider.robot.servo import ServoLayer
from spider.station import protocol, views
from spider.station.history import RunHistory
from spider.station.panel_source import PanelSource
from spider.station.twin_latch import TwinLatch

STATIC = Path(__file__).resolve().parent / "static"
COOKIE = "spider_station_token"
STATE_HZ = 30.0  # aim above the 20 Hz promised: a loaded machine loses a few
MAP_HZ = 2.0
SAVED_FILES = ("station_map.yaml", "station_map.pgm", "station_map.png", "adapt_gait.yaml", "adapt_description.yaml", "adapt.json")


class TokenGate:
    """ASGI middleware: the token once in the URL (``?token=``) sets a cookie; without it, 403 for everything."""

    def __init__(self, app: Any, token: str) -> None:
        self.app, self.token = app, token

    def _ok(self, value: str | None) -> bool:
        return value is not None and hmac.compare_digest(value.encode(), self.token.encode())

    async def __call__(self, scope: dict, receive: Any, send: Any) -> None:
        if scope["type"] not in ("http", "websocket"):
            return await self.app(scope, receive, send)
        query = parse_qs(scope.get("query_string", b"").decode("latin-1"))
        given = (query.get("token") or [None])[0]
        headers = {k.decode("latin-1").lower(): v.decode("latin-1") for k, v in scope.get("headers", [])}
        cookie = SimpleCookie(headers.get("cookie", ""))
        from_cookie = cookie[COOKIE].value if COOKIE in cookie else None
        if scope["type"] == "http":
            if self._ok(given):  # as Jupyter: token once in the URL, then a cookie; the URL loses it
                resp = RedirectResponse(scope.get("path", "/") or "/", status_code=303)
                resp.set_cookie(COOKIE, self.token, httponly=True, samesite="strict")
                return await resp(scope, receive, send)
            if not self._ok(from_cookie):
                return await PlainTextResponse("403: open the URL with the token that `spider station` printed",
                                               status_code=403)(scope, receive, send)
            return await self.app(scope, receive, send)
        origin, host = headers.get("origin"), headers.get("host")
        same_origin = origin is None or origin.split("://", 1)[-1] == host
        if not (self._ok(from_cookie) or self._ok(given)) or not same_origin:
            await receive()  # websocket.connect
            return await send({"type": "websocket.close", "code": 1008})  # uvicorn answers the handshake with 403
        return await self.app(scope, receive, send)


@dataclass
class Client:
    id: int
    ws: WebSocket
    sub: Any
    rejected: Counter = field(default_factory=Counter)
    sent: Counter = field(default_factory=Counter)
    connected_s: float = field(default_factory=time.monotonic)


class Station:
    """The panel's server side: clients, control, rejected counters; built on a session-like object.

    ``session`` needs ``.stream`` (spider.runtime.stream.StateStream), ``.robot`` (for its description) and
    optionally ``.out_dir`` (where "save map" writes). ``panel`` is the PanelSource the loop reads.
    """

    def __init__(self, session: Any, panel: PanelSource, limits: protocol.Limits, token: str | None = None,
                 adapt: Any = None) -> None:
        self.session, self.panel, self.limits = session, panel, limits
        self.adapt = adapt  # spider.station.adapt_runner.AdaptRunner: the "adapt" button (None: no button)
        self.desc = session.robot.description
        self.geom = self.desc.geometry()
        self.servo = ServoLayer(self.desc)
        self.token = token or secrets.token_urlsafe(18)
        self.clients: dict[int, Client] = {}
        self.controller: int | None = None
        self.rejected: Counter = Counter()
        self.last_rejection = ""
        self._next_id = 1
        self._lock = threading.Lock()
        self._cache: dict[str, tuple[int, str | None]] = {}  # kind -> (seq, encoded frame) shared by clients
        self.sim = hasattr(session.robot, "true_pose")
        estimator = getattr(session, "estimator", None)
        self.mode = "localization" if callable(getattr(estimator, "extra", None)) else "mapping"  # a localiser publishes particles
        self.history = session.stream.attach(RunHistory())
        self.twin_latch = session.stream.attach(TwinLatch())  # the twin's last alarm until acknowledged and cleared
        gait = getattr(session, "gait", None)
        if gait is not None:  # the panel's settings start from the robot's own
            panel.lost, panel.gait_lost = set(gait.lost_legs), lambda: tuple(gait.lost_legs)
            panel.settings["pattern"] = panel.settings["pattern"] or gait.pattern_name
            if panel.settings["height_m"] is None:
                panel.settings["height_m"] = float(gait.params.body_height_m)
        routes = [
            Route("/", self.index), Route("/download/{name}", self.download), WebSocketRoute("/ws", self.socket),
            Route("/favicon.ico", self.favicon),
            Mount("/static", StaticFiles(directory=STATIC), name="static"),
        ]
        self.app = TokenGate(Starlette(routes=routes), self.token)

    # ---- HTTP -------------------------------------------------------------------------------
    async def index(self, request: Any) -> Response:
        return FileResponse(STATIC / "index.html", headers={"Cache-Control": "no-store"})

    async def favicon(self, request: Any) -> Response:
        return FileResponse(STATIC / "favicon.svg", media_type="image/svg+xml")

    async def download(self, request: Any) -> Response:
        name = request.path_params["name"]
        out = getattr(self.session, "out_dir", None)
        if name not in SAVED_FILES or out is None or not (Path(out) / name).is_file():
            return PlainTextResponse("404: save the map (or run adapt) first", status_code=404)
        return FileResponse(Path(out) / name, filename=name)

    # ---- sockets ----------------------------------------------------------------------------
    async def socket(self, ws: WebSocket) -> None:
        await ws.accept()
        with self._lock:
            cid, self._next_id = self._next_id, self._next_id + 1
            client = Client(cid, ws, self.session.stream.subscribe(1))
            self.clients[cid] = client
            if self.controller is None:
                self.controller = cid
                self.panel.heard()
        hello = views.hello(self.desc, self.geom, self.limits, cid, self.sim)
        mode = getattr(self.session.robot, "lidar_mode", None)  # the mode at start (the loop's status has it once changed)
        hello["lidar_mode"] = views.plain(mode()) if mode is not None else None
        hello["mode"] = self.mode
        hello["history"] = self.history.view()
        hello["settings"] = dict(self.panel.settings)
        hello["adapt"] = self.adapt.hello() if self.adapt is not None else None
        hello["twin"] = views.twin_hello(getattr(self.session, "twin", None))
        await ws.send_text(protocol.encode("hello", hello))
        sender = asyncio.create_task(self._send_loop(client))
        try:
            await self._receive_loop(client)
        finally:
            sender.cancel()
            self.session.stream.unsubscribe(client.sub)
            with self._lock:
                self.clients.pop(cid, None)
                if self.controller == cid:
                    self.controller = None
                    self.panel.controller_gone("closed", cid)  # the controlling page went away: stop

    async def _receive_loop(self, c: Client) -> None:
        while True:
            msg = await c.ws.receive()
            if msg["type"] == "websocket.disconnect":
                if msg.get("code") == 1009:  # over the transport limit: closed by the websocket layer
                    self._reject(c, protocol.Rejected("oversized", f"message over {protocol.TRANSPORT_MAX_BYTES} bytes: socket closed"))
                return
            raw = msg.get("text") if msg.get("text") is not None else msg.get("bytes")
            try:
                kind, payload = protocol.decode(raw, self.limits)
            except protocol.Rejected as exc:
                self._reject(c, exc)
                await self._send(c, "rejected", {"kind": exc.kind, "reason": exc.reason})
                continue
            if kind == "take_control":
                self._take_control(c.id)
                continue
            if c.id != self.controller:
                if kind == "stop":  # any page may stop the robot; only the controlling page drives
                    self.panel.stop_from_watcher(c.id)
                elif kind != "ping":
                    self._reject(c, protocol.Rejected("not_in_control", f"{kind}: this page is watching; press 'take control'"))
                    await self._send(c, "rejected", {"kind": "not_in_control", "reason": "watching: press 'take control'"})
                continue
            if kind == "ping":
                self.panel.heard()
            elif kind == "save_map":
                await self._send(c, "saved", await anyio.to_thread.run_sync(self._save_map))
            elif kind == "adapt":
                reply = self.adapt.start() if self.adapt is not None else {"ok": False, "reason": "no adaptation in this station"}
                await self._send(c, "adapt", reply)
            else:
                reply = self.panel.submit(kind, payload)
                if reply is not None:
                    await self._send(c, "leg_lost" if kind == "leg_lost" else "leg", reply)

    def _take_control(self, cid: int) -> None:
        with self._lock:
            if self.controller != cid:
                if self.controller is not None:
                    self.panel.controller_gone("take_over", cid)  # the robot stops when control changes hands
                self.controller = cid
            self.panel.heard()

    def _reject(self, c: Client, exc: protocol.Rejected) -> None:
        with self._lock:
            self.rejected[exc.kind] += 1
            c.rejected[exc.kind] += 1
            self.last_rejection = f"{exc.kind}: {exc.reason}"

    async def _send(self, c: Client, kind: str, payload: Any) -> None:
        try:
            await c.ws.send_text(protocol.encode(kind, payload))
            c.sent[kind] += 1
        except (WebSocketDisconnect, RuntimeError):
            pass

    async def _send_loop(self, c: Client) -> None:
        """State at <= STATE_HZ from the latest snapshot; scan, map and grids when new. Never waits on the loop.

        The client's bounded subscription is read without waiting, on the event loop, every
        1/STATE_HZ: no worker-thread hop per frame (each hop is a GIL hand-over the loop thread
        may queue behind)."""
        period, map_period = 1.0 / STATE_HZ, 1.0 / MAP_HZ
        seen = {"scan": 0, "map": 0, "debug": 0}
        last = {"scan": 0.0, "map": 0.0, "debug": 0.0}
        try:
            while True:
                t0 = time.monotonic()
                queued = c.sub.drain()
                if not queued:
                    if c.sub.closed:
                        return
                    await asyncio.sleep(period / 4)
                    continue
                snap = queued[-1]
                await c.ws.send_text(self._frame("state", snap.tick, lambda: views.state(snap, self.geom, self.servo), c))
                c.sent["state"] += 1
                for kind, seq, make in (("scan", snap.scan_seq, views.scan), ("map", snap.map_seq, views.grid_map),
                                        ("debug", snap.debug_seq, views.debug)):
                    if seq == seen[kind] or (kind != "scan" and t0 - last[kind] < map_period):
                        continue
                    frame = self._cached(kind, seq, lambda: make(snap))
                    seen[kind] = seq
                    if frame is not None:
                        await c.ws.send_text(frame)
                        c.sent[kind] += 1
                        last[kind] = t0
                await asyncio.sleep(max(0.0, period - (time.monotonic() - t0)))
        except (WebSocketDisconnect, RuntimeError, asyncio.CancelledError):
            return

    def _cached(self, kind: str, seq: int, make: Any) -> str | None:
        hit = self._cache.get(kind)
        if hit is not None and hit[0] == seq:
            return hit[1]
        payload = make()
        frame = None if payload is None else protocol.encode(kind, payload)
        self._cache[kind] = (seq, frame)
        return frame

    def _frame(self, kind: str, seq: int, make: Any, c: Client) -> str:
        """The state frame: the shared part encoded once per tick (cached), this client's panel block spliced in."""
        hit = self._cache.get(kind)
        if hit is None or hit[0] != seq:
            shared = protocol.encode(kind, make())  # '["state",{...}]' (never an empty object)
            hit = (seq, shared[:-2] + ',"panel":')
            self._cache[kind] = hit
        return f"{hit[1]}{protocol.encode_value(self.panel_status(c))}}}]"

    def panel_status(self, c: Client) -> dict:
        p = self.panel
        return {"you": c.id, "controller": self.controller, "in_control": c.id == self.controller, "clients": len(self.clients),
                "rejected": dict(self.rejected), "rejected_total": sum(self.rejected.values()), "last_rejection": self.last_rejection,
                "watchdog_trips": p.watchdog_trips, "watchdog_tripped": p.watchdog_tripped, "held": p.status,
                "walking": p.walking, "stopped": dict(p.stopped), "settings": dict(p.settings), "lidar": self.history.lidar_view(),
                "mode": self.mode, "adapt": self.adapt.view() if self.adapt is not None else None,
                "lost_requested": sorted(p.lost), "twin_ack": p.acknowledged, "twin_alarm": self.twin_latch.view()}

    def _save_map(self) -> dict:
        snap = self.session.stream.latest
        out = getattr(self.session, "out_dir", None)
        if snap is None or snap.map is None or out is None:
            return {"ok": False, "reason": "no map yet" if out is not None else "no run folder"}
        path = write_map(Path(out) / "station_map.yaml", snap.map)
        return {"ok": True, "yaml": str(path), "files": [f"/download/{n}" for n in SAVED_FILES]}

    def status(self) -> dict:
        """Counters for tests and benchmarks."""
        with self._lock:
            return {"clients": {cid: {"sent": dict(c.sent), "rejected": dict(c.rejected), "dropped": c.sub.dropped}
                                for cid, c in self.clients.items()},
                    "controller": self.controller, "rejected": dict(self.rejected)}


class ServerThread:
    """uvicorn serving ``app`` in a daemon thread on an already bound socket (port 0: any free)."""

    def __init__(self, app: Any, host: str = "127.0.0.1", port: int = 0) -> None:
        self.sock = socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET, socket.SOCK_STREAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.sock.bind((host, port))
        self.host, self.port = host, self.sock.getsockname()[1]
        config = uvicorn.Config(app, log_level="warning", ws="websockets-sansio", ws_max_size=protocol.TRANSPORT_MAX_BYTES,
                                ws_ping_interval=None, lifespan="off")
        self.server = uvicorn.Server(config)
        self.thread = threading.Thread(target=self.server.run, kwargs={"sockets": [self.sock]}, name="station-http", daemon=True)

    def start(self, timeout_s: float = 10.0) -> "ServerThread":
        self.thread.start()
        t_end = time.monotonic() + timeout_s
        while not self.server.started:
            if time.monotonic() > t_end or not self.thread.is_alive():
                raise RuntimeError("station web server did not start")
            time.sleep(0.01)
        return self

    def url(self, token: str) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"http://{host}:{self.port}/?token={token}"

    def stop(self) -> None:
        self.server.should_exit = True
        self.thread.join(timeout=5)
        self.sock.close()


def limits_for(desc: Any, gait_params: Any) -> protocol.Limits:
    """The browser's limits from the robot: gait speed limits, joint limits, body height range."""
    return protocol.Limits(
        max_speed_mps=float(gait_params.max_speed_mps), max_yaw_rate_rad_s=float(gait_params.max_yaw_rate_rad_s),
        joint_lower_rad=desc.joint_lower_rad, joint_upper_rad=desc.joint_upper_rad,
        height_min_m=float(gait_params.lying_height_m) + 0.02, height_max_m=float(gait_params.body_height_m) * 1.4)
