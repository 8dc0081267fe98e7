"""Serving a recording to a web browser without surprises: the Rerun server this process starts, checked.

:func:`start_server` runs the ``rerun`` command of the rerun-sdk wheel (``--serve-web``: a gRPC proxy
and the web viewer) as a child process, and

* refuses a busy port at once with one line (:class:`ServeError`), instead of sending the recording to
  whatever holds it: another Rerun server, or a program that never answers;
* binds loopback (``127.0.0.1``) unless told otherwise;
* checks that the process listening on both ports is the child it started (on Linux, through
  ``/proc``; elsewhere: the child is alive and the ports answer), that the web port serves the viewer and
  the gRPC port answers gRPC;
* asks the kernel to stop the child if this process dies (Linux ``PR_SET_PDEATHSIG``), and
  :func:`serve_until_interrupted` stops it on Ctrl-C and SIGTERM, so no server is left behind.

Ports: ``0`` picks a free one (found by binding port 0, then handed to the child: another program could
take it in between; the ownership check would then fail with a clear message).
"""

from __future__ import annotations

import contextlib
import ipaddress
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import quote

DEFAULT_GRPC_PORT = 9876
DEFAULT_WEB_PORT = 9090
LOOPBACK = "127.0.0.1"


class ServeError(ValueError):
    """A server could not be started, or is not the one answering, or an address does not answer: a
    problem with the user's input or machine, stated in one line (a ValueError, so that every command
    reports it as one line, ``run --viewer serve`` included)."""


@dataclass
class Server:
    """A Rerun server started by this process."""

    proc: subprocess.Popen
    bind: str
    grpc_port: int
    web_port: int
    log: Path | None = field(default=None, repr=False)

    @property
    def host(self) -> str:
        """The address to connect to (loopback when bound to every interface)."""
        return LOOPBACK if self.bind in ("0.0.0.0", "::", "") else self.bind

    @property
    def grpc_url(self) -> str:
        """``rerun+http://HOST:PORT/proxy``: where recordings are sent."""
        return f"rerun+http://{_url_host(self.host)}:{self.grpc_port}/proxy"

    @property
    def web_url(self) -> str:
        """The page that opens the web viewer on this server's recordings."""
        return f"http://{_url_host(self.host)}:{self.web_port}/?url={quote(self.grpc_url, safe='')}"

    def alive(self) -> bool:
        """Whether the child still runs."""
        return self.proc.poll() is None

    def stop(self, timeout: float = 10.0) -> None:
        """SIGTERM the child, then SIGKILL it if it has not exited after ``timeout`` seconds."""
        global _CURRENT
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=timeout)
        if _CURRENT is self:
            _CURRENT = None
        if self.log is not None:
            self.log.unlink(missing_ok=True)


_CURRENT: Server | None = None


def current() -> Server | None:
    """The server this process started and is still running, if any."""
    return _CURRENT if _CURRENT is not None and _CURRENT.alive() else None


def _url_host(host: str) -> str:
    return f"[{host}]" if ":" in host else host


def _family(host: str) -> int:
    try:
        return socket.AF_INET6 if ipaddress.ip_address(host).version == 6 else socket.AF_INET
    except ValueError:
        return socket.AF_INET


def port_free(bind: str, port: int) -> bool:
    """Whether ``port`` can be bound on ``bind`` (and nothing answers on it there)."""
    host = LOOPBACK if bind in ("0.0.0.0", "") else "::1" if bind == "::" else bind
    with socket.socket(_family(host), socket.SOCK_STREAM) as probe:
        probe.settimeout(0.5)
        if probe.connect_ex((host, port)) == 0:
            return False
    with socket.socket(_family(bind or LOOPBACK), socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as the server does: TIME_WAIT is no obstacle
        try:
            s.bind((bind, port))
        except OSError:
            return False
    return True


def free_port(bind: str) -> int:
    """A port the kernel says is free on ``bind`` now."""
    with socket.socket(_family(bind or LOOPBACK), socket.SOCK_STREAM) as s:
        s.bind((bind, 0))
        return s.getsockname()[1]


def listening_pids(port: int) -> set[int] | None:
    """Processes with a listening TCP socket on ``port`` (Linux ``/proc``); None where it cannot be known."""
    inodes = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        try:
            lines = Path(table).read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            cols = line.split()
            if len(cols) > 9 and cols[3] == "0A" and int(cols[1].rsplit(":", 1)[1], 16) == port:  # 0A: LISTEN
                inodes.add(cols[9])
    if not Path("/proc/net/tcp").exists():
        return None
    pids = set()
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit():
            continue
        with contextlib.suppress(OSError):
            for fd in (proc / "fd").iterdir():
                with contextlib.suppress(OSError):
                    link = os.readlink(fd)
                    if link.startswith("socket:[") and link[8:-1] in inodes:
                        pids.add(int(proc.name))
                        break
    return pids


def rerun_binary() -> str:
    """The rerun executable itself. The ``rerun`` console script of the wheel is a Python wrapper that runs it
    as *its* child: stopping the wrapper would leave the server running, re-parented, holding the ports."""
    if os.environ.get("RERUN_CLI_PATH"):
        return os.environ["RERUN_CLI_PATH"]
    try:
        import rerun_cli
    except ImportError:
        rerun_cli = None
    if rerun_cli is not None:
        base = Path(rerun_cli.__file__).parent
        for cand in (base / "Rerun.app" / "Contents" / "MacOS" / "Rerun", base / "rerun", base / "rerun.exe"):
            if cand.is_file():
                return str(cand)
    found = shutil.which("rerun")
    if found is None:
        raise ServeError("the rerun executable (from the rerun-sdk wheel) was not found")
    return found


def _die_with_parent() -> None:  # runs in the child between fork and exec (Linux only)
    import ctypes

    with contextlib.suppress(Exception):
        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG


def _web_answers(host: str, port: int) -> bool:
    """Whether the web port serves a page naming the Rerun viewer."""
    import http.client

    try:
        conn = http.client.HTTPConnection(host, port, timeout=2)
        conn.request("GET", "/")
        body = conn.getresponse().read(65536).decode("utf-8", "replace").lower()
        conn.close()
    except (OSError, http.client.HTTPException):
        return False
    return "rerun" in body


def start_server(
    bind: str = LOOPBACK,
    port: int = DEFAULT_GRPC_PORT,
    web_port: int = DEFAULT_WEB_PORT,
    *,
    timeout: float = 30.0,
    memory_limit: str = "25%",
) -> Server:
    """Start the Rerun gRPC proxy and web viewer as a child process and check it is the one answering.

    Args:
        bind: the address to listen on; loopback by default (anything else exposes the recording).
        port: the gRPC port recordings are sent to (0: a free one).
        web_port: the port of the web viewer page (0: a free one).
        timeout: seconds to wait for both ports to answer.
        memory_limit: the server's buffer for late viewers (rerun's ``--server-memory-limit``).

    Raises:
        ServeError: a port is busy, the child exits or does not answer in time, or another process answers.
    """
    global _CURRENT
    if port and web_port and port == web_port:
        raise ServeError(f"--port and --web-port must differ, both are {port}")
    port = port or free_port(bind)
    web_port = web_port or free_port(bind)
    for p, what in ((port, "gRPC"), (web_port, "web viewer")):
        if not port_free(bind, p):
            raise ServeError(
                f"port {p} ({what}) on {bind} is in use by another program (a Rerun viewer? then send to it with "
                f"--connect rerun+http://{_url_host(LOOPBACK if bind in ('0.0.0.0', '::') else bind)}:{p}/proxy); "
                "choose free ports with --port and --web-port (0: any)"
            )
    import tempfile

    log = Path(tempfile.mkstemp(prefix="sgim-repro-rerun-", suffix=".log")[1])
    cmd = [
        rerun_binary(),
        "--serve-web",
        "--bind",
        bind,
        "--port",
        str(port),
        "--web-viewer-port",
        str(web_port),
        "--server-memory-limit",
        memory_limit,
    ]
    with open(log, "wb") as out:
        proc = subprocess.Popen(
            cmd,
            stdin=subprocess.DEVNULL,
            stdout=out,
            stderr=subprocess.STDOUT,
            preexec_fn=_die_with_parent if sys.platform.startswith("linux") else None,
            start_new_session=True,  # a Ctrl-C in the terminal reaches us; we stop the child ourselves
        )
    srv = Server(proc, bind, port, web_port, log)
    deadline = time.monotonic() + timeout
    host = srv.host
    try:
        while True:
            if proc.poll() is not None:
                tail = [ln for ln in log.read_text(errors="replace").splitlines() if ln.strip()][-1:] or ["(no output)"]
                raise ServeError(f"the rerun server exited with code {proc.returncode}: {_strip_ansi(tail[0])[:200]}")
            ready = [not port_free(bind, p) for p in (port, web_port)]
            if all(ready) and _web_answers(host, web_port) and speaks_grpc(host, port):
                break
            if time.monotonic() > deadline:
                raise ServeError(f"the rerun server did not open {bind}:{port} and :{web_port} within {timeout:.0f} s")
            time.sleep(0.1)
        for p in (port, web_port):
            pids = listening_pids(p)
            if pids is not None and proc.pid not in pids:
                who = ", ".join(map(str, sorted(pids))) or "an unknown process"
                raise ServeError(
                    f"port {p} answers, but from process {who}, not the rerun server started here ({proc.pid})"
                )
    except BaseException:
        srv.stop()
        raise
    _CURRENT = srv
    return srv


def _strip_ansi(text: str) -> str:
    import re

    return re.sub(r"\x1b\[[0-9;]*m", "", text)


def speaks_grpc(host: str, port: int, timeout: float = 3.0) -> bool:
    """Whether ``host:port`` answers a gRPC-web request like a gRPC server (Rerun's proxy and viewers do:
    the web viewer talks gRPC-web to them). A program that accepts connections and never answers, or
    answers something else, is not sent a recording (the SDK would wait for it forever)."""
    probe = (
        f"POST /sgim_repro.Probe/Probe HTTP/1.1\r\nHost: {host}:{port}\r\n"
        "Content-Type: application/grpc-web\r\nContent-Length: 0\r\nConnection: close\r\n\r\n"
    ).encode()
    try:
        with socket.create_connection((host, port), timeout=timeout) as s:
            s.sendall(probe)
            head = s.recv(4096).decode("latin-1").lower()
    except OSError:
        return False
    return head.startswith("http/1.1") and "grpc-status" in head


def check_reachable(url: str, timeout: float = 3.0) -> None:
    """Raise :class:`ServeError` unless a gRPC server answers at the host and port of ``url``
    (``rerun+http://HOST:PORT/proxy``; for ``rerun+https`` only that the port accepts connections)."""
    from urllib.parse import urlsplit

    u = urlsplit(url)
    if u.scheme not in ("rerun", "rerun+http", "rerun+https") or u.path.rstrip("/") != "/proxy" or not u.port:
        raise ServeError(f"--connect {url}: expected rerun+http://HOST:PORT/proxy (or HOST:PORT, or PORT)")
    try:
        with socket.create_connection((u.hostname, u.port), timeout=timeout):
            pass
    except OSError as exc:
        raise ServeError(f"--connect {url}: nothing answers at {u.hostname}:{u.port} ({exc.strerror or exc})") from None
    if u.scheme != "rerun+https" and not speaks_grpc(u.hostname, u.port, timeout):
        raise ServeError(
            f"--connect {url}: {u.hostname}:{u.port} accepts connections but does not answer like a Rerun viewer "
            "or server (gRPC); is it another program?"
        )


def connect_url(addr: str) -> str:
    """``PORT``, ``HOST:PORT`` or a full ``rerun+http://HOST:PORT/proxy`` URL as the full URL."""
    a = addr.strip()
    if a.isdigit():
        return f"rerun+http://{LOOPBACK}:{a}/proxy"
    if "://" not in a:
        return f"rerun+http://{a}/proxy"
    return a


def serve_until_interrupted(say, server: Server | None = None) -> None:
    """Print where to look, keep ``server`` (default: the one this process started) up until Ctrl-C or
    SIGTERM, then stop it. Returns normally: stopping the server is the way a serve ends."""
    srv = server or current()
    if srv is None:
        return
    loopback = srv.bind in (LOOPBACK, "::1", "localhost")
    where = "on loopback" if loopback else f"on {srv.bind} (reachable from the network)"
    try:  # the announcement inside: a signal sent as soon as it is read may arrive while it is still written
        say(f"serving {where}: open {srv.web_url} (Ctrl-C to stop)")
        while srv.alive():
            time.sleep(0.2)
        say(f"the rerun server exited (code {srv.proc.returncode})")
    except KeyboardInterrupt:  # Ctrl-C, or SIGTERM turned into an exception by the CLI
        pass
    finally:
        srv.stop()
    say(f"stopped the rerun server (pid {srv.proc.pid})")
