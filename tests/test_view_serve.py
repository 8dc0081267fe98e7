"""Serving that cannot go wrong: a busy port is one line and a non-zero exit, the server started is the one
answering, Ctrl-C and SIGTERM leave no process of ours listening, --connect checks its address.

The CLI is started as a subprocess with ``python -P`` (the checkout's source folder must not shadow the
installed ``sgim_repro.cli``); never a native viewer (no display here), never the default ports.
"""

import os
import re
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from typer.testing import CliRunner

from sgim_repro.cli.app import app
from sgim_repro.experiment import RunConfig
from sgim_repro.run_dirs import run_to_dir
from sgim_repro.viewers import serve

CLI = [sys.executable, "-P", "-c", "from sgim_repro.cli.app import main; main()"]
pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="checks listeners through /proc")


@pytest.fixture(scope="module")
def run_dir(world, tmp_path_factory):
    out = tmp_path_factory.mktemp("runs")
    return run_to_dir(RunConfig(movements=300), 0, out, world=world).path


@pytest.fixture
def env(tmp_path):
    e = dict(os.environ)
    e["XDG_CACHE_HOME"] = str(tmp_path / "cache")
    return e


def listen_on_free_port() -> socket.socket:
    """A socket listening on a free loopback port: another program holding it."""
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    s.listen()
    return s


def answers(port: int) -> bool:
    with socket.socket() as s:
        s.settimeout(0.5)
        return s.connect_ex(("127.0.0.1", port)) == 0


@pytest.mark.parametrize("command", ["view", "run"])
@pytest.mark.parametrize("which", ["--port", "--web-port"])
def test_a_busy_port_is_one_line_and_a_non_zero_exit(run_dir, env, which, command, tmp_path):
    """``view --serve`` and ``run --viewer serve`` alike; ``run`` checks the server before writing any run."""
    holder = listen_on_free_port()
    port = holder.getsockname()[1]
    other = "--web-port" if which == "--port" else "--port"
    serving = (
        ["view", str(run_dir), "--serve"]
        if command == "view"
        else ["run", "--movements", "50", "--out", str(tmp_path / "runs"), "--viewer", "serve"]
    )
    try:
        res = subprocess.run(
            [*CLI, *serving, which, str(port), other, "0"],
            capture_output=True,
            text=True,
            timeout=120,
            env=env,
        )
    finally:
        holder.close()
    assert res.returncode == 2, res.stdout + res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1, res.stderr
    assert lines[0].startswith("error: port ") and f"{port}" in lines[0] and "in use" in lines[0]
    assert "Traceback" not in res.stderr and "serving" not in res.stdout
    assert not (tmp_path / "runs").exists()


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_after_a_signal_no_process_of_ours_listens(run_dir, env, sig):
    proc = subprocess.Popen(
        [*CLI, "view", str(run_dir), "--serve", "--port", "0", "--web-port", "0", "--animate", "none"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    try:
        line = ""
        deadline = time.monotonic() + 180
        while time.monotonic() < deadline and "serving" not in line:
            line = proc.stdout.readline()
            assert line or proc.poll() is None, proc.stderr.read()
        m = re.search(r"http://127\.0\.0\.1:(\d+)/\?url=rerun%2Bhttp%3A%2F%2F127\.0\.0\.1%3A(\d+)%2Fproxy", line)
        assert m, line
        web, grpc = int(m.group(1)), int(m.group(2))
        assert answers(web) and answers(grpc)
        owners = serve.listening_pids(grpc) | serve.listening_pids(web)
        assert len(owners) == 1
        (server_pid,) = owners
        assert server_pid != proc.pid
        with open(f"/proc/{server_pid}/stat") as f:
            assert int(f.read().rsplit(")", 1)[1].split()[1]) == proc.pid  # the server is our child
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, err
    assert "stopped the rerun server" in out
    assert not answers(web) and not answers(grpc)
    assert serve.listening_pids(web) == set() and serve.listening_pids(grpc) == set()
    status = Path(f"/proc/{server_pid}/status")
    assert not status.exists() or "zombie" in status.read_text()  # the server process is gone


def test_start_server_checks_and_stops(tmp_path):
    srv = serve.start_server(port=0, web_port=0)
    try:
        assert srv.alive() and srv.bind == "127.0.0.1"
        assert serve.listening_pids(srv.grpc_port) == {srv.proc.pid}
        assert srv.web_url.startswith(f"http://127.0.0.1:{srv.web_port}/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A")
        with pytest.raises(serve.ServeError, match=f"port {srv.grpc_port} .*in use") as err:
            serve.start_server(port=srv.grpc_port, web_port=0)  # our own server holds it: refused, not reused
        from sgim_repro.cli.common import describe_error

        assert describe_error(err.value) == str(err.value)  # one line in every command (run --viewer serve too)
    finally:
        srv.stop()
    assert not srv.alive() and not answers(srv.grpc_port) and serve.current() is None


def test_connect_sends_to_a_running_server_and_checks_the_address(run_dir):
    runner = CliRunner()
    holder = listen_on_free_port()
    free = holder.getsockname()[1]
    holder.close()  # now nothing listens there
    res = runner.invoke(app, ["view", str(run_dir), "--connect", str(free)])
    assert res.exit_code == 2 and "nothing answers" in res.output and len(res.output.strip().splitlines()) == 1
    res = runner.invoke(app, ["view", str(run_dir), "--connect", "http://example.org/x"])
    assert res.exit_code == 2 and "expected rerun+http://HOST:PORT/proxy" in res.output
    mute = listen_on_free_port()  # accepts connections, never answers: the SDK would wait for it forever
    try:
        t0 = time.monotonic()
        res = runner.invoke(app, ["view", str(run_dir), "--connect", str(mute.getsockname()[1])])
        assert res.exit_code == 2 and "does not answer like a Rerun viewer" in res.output
        assert time.monotonic() - t0 < 30
    finally:
        mute.close()
    srv = serve.start_server(port=0, web_port=0)
    try:
        res = runner.invoke(app, ["view", str(run_dir), "--connect", srv.grpc_url, "--animate", "none"])
        assert res.exit_code == 0, res.output
        assert f"to {srv.grpc_url}" in res.output
    finally:
        srv.stop()


def test_serve_options_are_checked(run_dir):
    runner = CliRunner()
    res = runner.invoke(app, ["view", str(run_dir), "--serve", "--port", "70000"])
    assert res.exit_code == 2
    res = runner.invoke(app, ["view", str(run_dir), "--serve", "--connect", "9876"])
    assert res.exit_code == 2 and "choose one of --save, " in res.output and "(got --serve and --connect)" in res.output
    res = runner.invoke(app, ["view", str(run_dir), "--serve", "--port", "5000", "--web-port", "5000"])
    assert res.exit_code == 2 and "must differ" in res.output


def test_a_live_view_takes_the_serve_options_of_view(world):
    """What `run --viewer serve` uses: LiveView starts the server on the ports and address it is given, before
    any run, gives each run a sink streaming to it, and stops it when the serve ends."""
    import threading

    from sgim_repro.experiment import run
    from sgim_repro.viewers.live import LiveView

    with pytest.raises(serve.ServeError, match="must differ"):
        LiveView("serve", port=5000, web_port=5000)
    with pytest.raises(ValueError, match="--animate: "):
        LiveView("serve", port=0, web_port=0, animate="3,x")  # refused before any server starts
    assert serve.current() is None
    live = LiveView("serve", port=0, web_port=0, bind="127.0.0.1", animate="none", trace="first")
    srv = live.server
    try:
        assert srv.alive() and serve.listening_pids(srv.grpc_port) == {srv.proc.pid}
        with pytest.raises(serve.ServeError, match=f"port {srv.grpc_port} .*in use"):
            LiveView("serve", port=srv.grpc_port, web_port=0)
        sink = live.sink("live-serve", world)
        assert sink.trace == "first"
        run(RunConfig(movements=120), 0, sink, world=world)
        sink.close()
        said: list[str] = []
        threading.Timer(1.0, srv.proc.terminate).start()  # as if the server went away while serving
        live.finish(said.append)
        assert said[0] == f"serving on loopback: open {srv.web_url} (Ctrl-C to stop)", said
        assert said[-1].startswith("stopped the rerun server")
    finally:
        live.stop()
    assert not srv.alive() and not answers(srv.grpc_port) and serve.current() is None


FREE_PORTS = ("--port", "0", "--web-port", "0", "--animate", "none")


def test_run_viewer_serve_serves_on_its_ports_and_sigterm_stops_the_server(env, tmp_path):
    proc = subprocess.Popen(
        [*CLI, "run", "--movements", "60", "--out", str(tmp_path / "runs"), "--viewer", "serve", "-q", *FREE_PORTS],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    try:
        seen, line = [], ""
        deadline = time.monotonic() + 180
        while time.monotonic() < deadline and "serving" not in line:
            line = proc.stdout.readline()
            seen.append(line)
            assert line or proc.poll() is None, "".join(seen) + proc.stderr.read()
        m = re.search(r"http://127\.0\.0\.1:(\d+)/", line)
        assert m, "".join(seen)
        web = int(m.group(1))
        assert answers(web)
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, out + err
    assert "stopped the rerun server" in out
    assert not answers(web) and serve.listening_pids(web) == set()
    assert [p.name for p in (tmp_path / "runs").iterdir()] and all(
        (p / "events.mcap").exists() for p in (tmp_path / "runs").iterdir()
    )
