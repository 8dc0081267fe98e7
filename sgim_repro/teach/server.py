"""The teaching page's web server: the page, the world it draws, and the API a :class:`~.person.Bridge` answers.

:func:`make_app` builds the Starlette application, :class:`TeachServer` runs it with uvicorn in a daemon thread
(the main thread runs the learner and handles Ctrl-C: uvicorn installs no signal handler outside the main
thread). Routes:

* ``GET /``: the page; ``GET /static/<name>``: its script and style sheet (plain files of ``page/``);
* ``GET /api/world``: :func:`world_view`, what the page needs to draw the world and label the controls;
* ``GET /api/state?since=N``: :meth:`Bridge.state <.person.Bridge.state>` (the page's poll);
* ``POST /api/preview`` ``{"request_id": i, "policy": [...]}``: :meth:`Bridge.preview <.person.Bridge.preview>`;
* ``POST /api/answer`` ``{"request_id": i, "policy": [...] | null}``: :meth:`Bridge.answer
  <.person.Bridge.answer>` (a null or absent policy skips the request).

What the page sends is parsed as JSON data and nothing else: a body must be a JSON object (standard JSON, no
``NaN``), of at most :data:`MAX_BODY` bytes, sent as ``application/json`` (a cross-site form cannot send that
without the browser asking first, and the server never allows it). A policy must be a JSON array of numbers;
the Bridge checks its length and range. Every refusal is an HTTP error with ``{"error": "<one line>"}``.
The server answers only requests addressed to its own host name (loopback by default), which keeps other web
sites out through DNS rebinding. starlette and uvicorn are imported when an application or a server is built.
"""

from __future__ import annotations

import json
import math
import os
import socket
import threading
import time
from collections.abc import Awaitable, Callable, Sequence
from importlib import resources
from typing import TYPE_CHECKING, Any

from .person import Bridge, TeachError

if TYPE_CHECKING:
    from starlette.applications import Starlette
    from starlette.requests import Request
    from starlette.responses import Response

#: Largest request body taken (bytes).
MAX_BODY = 64 * 1024
#: Host names a loopback server answers to.
LOOPBACK_HOSTS = ("127.0.0.1", "localhost", "::1")
#: The page's files (in ``page/``) and their media types.
PAGE_FILES = {
    "index.html": "text/html; charset=utf-8",
    "teach.js": "text/javascript; charset=utf-8",
    "teach.css": "text/css; charset=utf-8",
}
#: Headers of every response: nothing cached, nothing sniffed, nothing fetched from elsewhere, never framed.
HEADERS = {
    "Cache-Control": "no-store",
    "X-Content-Type-Options": "nosniff",
    "Content-Security-Policy": (
        "default-src 'self'; img-src 'self' data:; object-src 'none'; base-uri 'none'; form-action 'none'; "
        "frame-ancestors 'none'"
    ),
    "Referrer-Policy": "no-referrer",
}

_JOINTS = ("shoulder", "elbow", "wrist")


class _Refused(Exception):
    """A request the server does not take: its HTTP status and a one-line reason."""

    def __init__(self, status: int, message: str) -> None:
        super().__init__(message)
        self.status = status
        self.message = message


def world_view(env: Any) -> dict:
    """What the page shows of ``env``, as JSON-able data: a function of the environment only.

    Args:
        env: an :class:`~sgim_repro.env.base.Environment`. The tabletop arm (``env.name == "tabletop"``, with
            ``config.link_lengths``) gets its parameters named per joint, hints in the units of its physics
            and the arm for the drawing; another environment gets ``"parameter i"`` and no arm.

    Returns:
        ``{"env", "policy_dim", "parameters": [{"index", "label", "group", "hint"}], "groups": [{"name",
        "parameters"}], "spaces": [{"name", "labels", "low", "high"}], "arm": {"link_lengths", "joints",
        "angle_limits", "mirror", "ball_radius", "release_at_end"} or None, "tips": [str]}``. With an arm (link
        lengths in m; the joints' angle limits in rad, each angle relative to the previous link; whether the body
        is mirrored; the ball's radius; the release parameter from which the hand lets the ball go at the end of
        the movement, as a place needs), outcomes are polar ``(angle_rad, distance_m)`` from the shoulder: the
        point ``(d cos a, d sin a)`` of the table, the arm at rest along ``+x``.
    """
    dim = int(env.policy_dim)
    spaces = [
        {"name": s.name, "labels": list(s.labels), "low": [float(x) for x in s.low], "high": [float(x) for x in s.high]}
        for s in env.spaces
    ]
    view: dict[str, Any] = {"env": str(getattr(env, "name", type(env).__name__)), "policy_dim": dim, "spaces": spaces}
    cfg = getattr(env, "config", None)
    links = getattr(cfg, "link_lengths", None)
    if getattr(env, "name", None) == "tabletop" and dim == 3 * len(_JOINTS) + 1 and links is not None:
        view.update(_tabletop_view(cfg, [float(x) for x in links], getattr(env, "body", None)))
    else:
        view["parameters"] = [
            {"index": i, "label": f"parameter {i}", "group": "policy", "hint": ""} for i in range(dim)
        ]
        view["groups"] = [{"name": "policy", "parameters": list(range(dim))}]
        view["arm"] = None
        view["tips"] = []
    return view


def _tabletop_view(cfg: Any, links: list[float], body: Any) -> dict:
    limits = (
        f"-{cfg.shoulder_limit_deg:g} to {cfg.shoulder_limit_deg:g} degrees",
        f"-{cfg.elbow_limit:g} to {cfg.elbow_limit:g} rad",
        f"-{cfg.wrist_limit:g} to {cfg.wrist_limit:g} rad",
    )
    dead, vmax, T = cfg.velocity_dead_zone, cfg.max_final_velocity, cfg.duration
    full = cfg.release_saturation - 1.0  # the release parameter from which the hand lets go at T
    params = []
    for j, joint in enumerate(_JOINTS):
        rel = "" if j == 0 else f", relative to the {_JOINTS[j - 1]}'s link"
        params += [
            {
                "label": f"{joint} mid-way",
                "hint": f"the {joint}'s angle half-way through the movement{rel}: -1..1 is {limits[j]} (+ turns left)",
            },
            {"label": f"{joint} end", "hint": f"the {joint}'s angle at the end of the movement ({T:g} s), same scale"},
            {
                "label": f"{joint} end speed",
                "hint": f"how fast the {joint} still turns at the end: -1..1 is -{vmax:g}..{vmax:g} rad/s, "
                f"none within -{dead:g}..{dead:g}",
            },
        ]
    params.append(
        {
            "label": "release time",
            "hint": f"when the hand lets the ball go: -1 is half-way ({T / 2:g} s), {full:g} or more the end ({T:g} s)",
        }
    )
    for i, p in enumerate(params):
        p["index"] = i
        p["group"] = _JOINTS[i // 3] if i < 9 else "release"
    return {
        "parameters": params,
        "groups": [{"name": g, "parameters": [3 * j, 3 * j + 1, 3 * j + 2]} for j, g in enumerate(_JOINTS)]
        + [{"name": "release", "parameters": [9]}],
        "arm": {
            "link_lengths": links,
            "joints": list(_JOINTS),
            "angle_limits": [math.radians(cfg.shoulder_limit_deg), float(cfg.elbow_limit), float(cfg.wrist_limit)],
            "mirror": bool(getattr(body, "mirror", False)),
            "ball_radius": float(cfg.ball_radius),
            "release_at_end": round(float(full), 9),  # 0.6, not 1.6 - 1.0 = 0.6000000000000001
        },
        "tips": [
            f"A place: the hand lets go still (the ball moves under {cfg.v_place:g} m/s). Set the three end speeds "
            f"near 0 and the release time to {full:g} or more: the ball stays where the hand ends.",
            "A throw: the hand lets go moving. Give the joints end speeds, or let go before the end.",
        ],
    }


def _one_line(text: str) -> str:
    return " ".join(str(text).split()) or "error"


def _error(status: int, message: str) -> Response:
    from starlette.responses import JSONResponse

    return JSONResponse({"error": _one_line(message)}, status_code=status, headers=HEADERS)


def _host_name(header: str | None) -> str | None:
    """The host name of a ``Host`` header (no port, no brackets, lower case), or None if there is none."""
    if not header:
        return None
    host = header.strip().lower()
    if host.startswith("["):
        end = host.find("]")
        return host[1:end] if end > 0 else None
    return host.rsplit(":", 1)[0] if host.count(":") == 1 else host


def _reject_constant(name: str) -> float:
    raise ValueError(f"{name} is not a number in JSON")


def _parse_object(body: bytes) -> dict:
    """A request body as a JSON object, or :class:`_Refused` (400) saying what is wrong with it."""
    if not body.strip():
        raise _Refused(400, "the request body is empty: expected a JSON object")
    try:
        data = json.loads(body.decode("utf-8"), parse_constant=_reject_constant)
    except UnicodeDecodeError:
        raise _Refused(400, "the request body is not UTF-8 text: expected a JSON object") from None
    except RecursionError:
        raise _Refused(400, "the request body is not a JSON object: nested too deeply") from None
    except ValueError as exc:
        raise _Refused(400, f"the request body is not valid JSON: {exc}") from None
    if not isinstance(data, dict):
        raise _Refused(400, f"the request body must be a JSON object, got a JSON {_json_type(data)}")
    return data


def _json_type(value: Any) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "boolean"
    if isinstance(value, int | float):
        return "number"
    if isinstance(value, str):
        return "string"
    return "array" if isinstance(value, list) else "object"


def _fields(data: dict, *, policy_required: bool) -> tuple[Any, list[float] | None]:
    """``request_id`` and ``policy`` of a body (the policy as floats, or None); :class:`_Refused` otherwise."""
    unknown = sorted(set(data) - {"request_id", "policy"})
    if unknown:
        raise _Refused(400, f"unknown field(s) {', '.join(map(repr, unknown))}: expected request_id and policy")
    if "request_id" not in data:
        raise _Refused(400, "request_id is missing")
    policy = data.get("policy")
    if policy is None:
        if policy_required:
            raise _Refused(400, "policy is missing: expected an array of numbers")
        return data["request_id"], None
    if not isinstance(policy, list):
        raise _Refused(400, f"policy must be an array of numbers, got a JSON {_json_type(policy)}")
    out = []
    for i, x in enumerate(policy):
        if isinstance(x, bool) or not isinstance(x, int | float):
            raise _Refused(400, f"policy item {i} is a JSON {_json_type(x)} ({json.dumps(x)[:40]}), not a number")
        try:
            v = float(x)
        except OverflowError:
            v = math.inf
        out.append(v)
    return data["request_id"], out


def _page_files() -> dict[str, bytes]:
    folder = resources.files(__package__).joinpath("page")
    return {name: folder.joinpath(name).read_bytes() for name in PAGE_FILES}


def make_app(bridge: Bridge, world_view: dict, *, allowed_hosts: Sequence[str] | None = LOOPBACK_HOSTS) -> Starlette:
    """The teaching page's application (routes in the module docstring).

    Args:
        bridge: the learner's side (the Bridge calls run in worker threads: a preview executes a movement).
        world_view: what ``GET /api/world`` sends (:func:`world_view` of the learner's environment).
        allowed_hosts: the host names requests may be addressed to (the ``Host`` header); None: any.

    Returns:
        A Starlette application.
    """
    from starlette.applications import Starlette
    from starlette.concurrency import run_in_threadpool
    from starlette.exceptions import HTTPException
    from starlette.responses import JSONResponse, Response
    from starlette.routing import Route

    files = _page_files()
    view = json.loads(json.dumps(world_view, allow_nan=False))  # a copy, and JSON-able now rather than per request
    hosts = None if allowed_hosts is None else {h.strip("[]").lower() for h in allowed_hosts}

    def endpoint(fn: Callable[[Request], Awaitable[Any]]) -> Callable[[Request], Awaitable[Response]]:
        async def wrapped(request: Request) -> Response:
            if hosts is not None and _host_name(request.headers.get("host")) not in hosts:
                return _error(400, f"this server answers requests to {', '.join(sorted(hosts))} only")
            try:
                out = await fn(request)
            except _Refused as exc:
                return _error(exc.status, exc.message)
            except TeachError as exc:
                return _error(400, str(exc))
            if isinstance(out, Response):
                return out
            return JSONResponse(out, headers=HEADERS)

        return wrapped

    async def read_object(request: Request) -> dict:
        ctype = request.headers.get("content-type", "").split(";")[0].strip().lower()
        if ctype != "application/json":
            raise _Refused(415, f"send the body as application/json, not {ctype or 'no content type'}")
        declared = request.headers.get("content-length", "")
        if declared.isascii() and declared.isdigit() and int(declared) > MAX_BODY:
            raise _Refused(413, f"the request body is {int(declared)} bytes: at most {MAX_BODY} are taken")
        chunks, size = [], 0
        async for chunk in request.stream():
            size += len(chunk)
            if size > MAX_BODY:
                raise _Refused(413, f"the request body is larger than {MAX_BODY} bytes")
            chunks.append(chunk)
        return _parse_object(b"".join(chunks))

    def static(name: str) -> Callable[[Request], Awaitable[Response]]:
        async def serve(request: Request) -> Response:
            return Response(files[name], media_type=PAGE_FILES[name], headers=HEADERS)

        return endpoint(serve)

    async def static_file(request: Request) -> Response:
        name = request.path_params["name"]
        if name not in files:
            raise _Refused(404, f"no page file {name!r}")
        return Response(files[name], media_type=PAGE_FILES[name], headers=HEADERS)

    async def world(request: Request) -> dict:
        return view

    async def state(request: Request) -> dict:
        raw = request.query_params.get("since", "0")
        if not (raw.isascii() and raw.isdigit()) or len(raw) > 18:
            raise _Refused(400, f"since must be a whole number >= 0, got {raw[:40]!r}")
        return await run_in_threadpool(bridge.state, int(raw))

    async def preview(request: Request) -> dict:
        request_id, policy = _fields(await read_object(request), policy_required=True)
        return await run_in_threadpool(bridge.preview, request_id, policy)

    async def answer(request: Request) -> dict:
        request_id, policy = _fields(await read_object(request), policy_required=False)
        return await run_in_threadpool(bridge.answer, request_id, policy)

    async def http_error(request: Request, exc: Exception) -> Response:
        status = exc.status_code if isinstance(exc, HTTPException) else 500
        what = {404: f"no such page: {request.url.path}", 405: f"{request.method} is not allowed here"}
        return _error(status, what.get(status, getattr(exc, "detail", "") or f"HTTP {status}"))

    routes = [
        Route("/", static("index.html"), methods=["GET"]),
        Route("/index.html", static("index.html"), methods=["GET"]),
        Route("/static/{name}", endpoint(static_file), methods=["GET"]),
        Route("/api/world", endpoint(world), methods=["GET"]),
        Route("/api/state", endpoint(state), methods=["GET"]),
        Route("/api/preview", endpoint(preview), methods=["POST"]),
        Route("/api/answer", endpoint(answer), methods=["POST"]),
    ]
    return Starlette(routes=routes, exception_handlers={404: http_error, 405: http_error})


class TeachServer:
    """The teaching page served by uvicorn in a daemon thread.

    Args:
        bridge: the learner's side.
        view: what the page draws; default :func:`world_view` of ``bridge.env``.
        host: the address to listen on (loopback by default: only this machine can reach the page).
        port: the port; 0 picks a free one (:attr:`url` has it after :meth:`start`).

    Usable as a context manager (start on enter, stop on exit).
    """

    def __init__(self, bridge: Bridge, view: dict | None = None, *, host: str = "127.0.0.1", port: int = 0) -> None:
        self.bridge = bridge
        self.host = host
        self.port = port
        self.view = world_view(bridge.env) if view is None else view
        self._server: Any = None
        self._thread: threading.Thread | None = None
        self._socket: socket.socket | None = None
        self._failure: BaseException | None = None

    @property
    def url(self) -> str:
        """The page's address (the actual port once started)."""
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"http://{host}:{self.port}/"

    def start(self, timeout: float = 10.0) -> TeachServer:
        """Listen and serve; returns once the server answers.

        Raises:
            OSError: the address cannot be listened on (a busy port, an unknown host).
            RuntimeError: already started, or the server did not come up within ``timeout`` seconds.
        """
        import uvicorn

        if self._thread is not None:
            raise RuntimeError("the teaching server is already started")
        family = socket.AF_INET6 if ":" in self.host else socket.AF_INET
        sock = socket.socket(family, socket.SOCK_STREAM)
        try:
            if os.name == "posix":  # a restart may bind while the last run's connections linger (TIME_WAIT)
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            sock.bind((self.host, self.port))
        except OSError as exc:
            sock.close()
            raise OSError(exc.errno, f"cannot listen on {self.host}:{self.port}: {exc.strerror or exc}") from None
        self._socket = sock
        self.port = sock.getsockname()[1]
        loopback = self.host in LOOPBACK_HOSTS or self.host.startswith("127.")
        app = make_app(self.bridge, self.view, allowed_hosts=(*LOOPBACK_HOSTS, self.host) if loopback else None)
        config = uvicorn.Config(
            app,
            log_config=None,
            log_level="warning",
            access_log=False,
            lifespan="off",
            http="h11",
            ws="none",
            loop="asyncio",
            interface="asgi3",
            server_header=False,
            timeout_graceful_shutdown=2,
        )
        self._server = server = uvicorn.Server(config)
        self._thread = threading.Thread(target=self._serve, name="sgim-teach-server", daemon=True)
        self._thread.start()
        deadline = time.monotonic() + timeout
        while not server.started and self._thread.is_alive() and time.monotonic() < deadline:
            time.sleep(0.02)
        if not server.started:
            failure = self._failure
            self._shutdown(timeout)
            raise RuntimeError(f"the teaching server did not start: {failure or f'not up after {timeout:g} s'}")
        return self

    def _serve(self) -> None:
        try:
            self._server.run(sockets=[self._socket])
        except BaseException as exc:  # noqa: BLE001 - reported by start(); a thread's error would only be printed
            self._failure = exc

    def stop(self, timeout: float = 5.0) -> None:
        """Stop serving (idempotent); a request pending or asked later raises
        :class:`~.person.TeachingStopped` in the learner's thread (:meth:`Bridge.stop <.person.Bridge.stop>`)."""
        self.bridge.stop()
        self._shutdown(timeout)

    def _shutdown(self, timeout: float) -> None:
        if self._server is not None:
            self._server.should_exit = True
        if self._thread is not None:
            self._thread.join(timeout)
        if self._socket is not None:
            self._socket.close()
            self._socket = None

    def __enter__(self) -> TeachServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()
