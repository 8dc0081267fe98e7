"""The teaching page and its server: the API against a Bridge asked from a thread, then the page in a browser.

The learner's side is played by a thread calling :meth:`Bridge.ask`; the page's side by urllib (the API) or by
a headless Chromium driven with Playwright (the page: sliders, buttons, the canvas), which is skipped when
Playwright or a Chromium is missing. ``SGIM_REPRO_SCREENSHOTS=1`` also writes ``docs/screenshots/teach.png``.
"""

from __future__ import annotations

import json
import os
import shutil
import threading
import time
import urllib.error
import urllib.request
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from sgim_repro.env.base import OutcomeSpace
from sgim_repro.experiment import RunConfig, load_world
from sgim_repro.teach.person import Bridge, PersonAnswer, PersonRequest, TeachingStopped
from sgim_repro.teach.server import MAX_BODY, TeachServer, world_view

#: A movement on the sliders' grid (two decimals): a throw that stops 1.92 m away, 45 degrees to the left.
THROW = (-0.36, 0.24, 0.16, -0.79, -0.12, -0.22, 0.41, -0.82, -0.66, 0.03)
SCREENSHOT = Path(__file__).resolve().parents[1] / "docs" / "screenshots" / "teach.png"


@pytest.fixture(scope="module")
def env():
    """The default world's tabletop arm."""
    return load_world(RunConfig()).env


def request(i: int, request: str = "mimicry", kind: str = "throw", goal: tuple[float, ...] = (0.5, 2.0)):
    return PersonRequest(
        i, episode=2 * i + 1, movements_before=50 * i, teacher=3, request=request, kind=kind, goal=goal
    )


class Asker:
    """``bridge.ask(req)`` in a thread, as the learner asks; :meth:`result` is its answer (or raises its error)."""

    def __init__(self, bridge: Bridge, req: PersonRequest) -> None:
        self.bridge, self.req = bridge, req
        self.answer: PersonAnswer | None = None
        self.error: BaseException | None = None
        self.thread = threading.Thread(target=self._ask, daemon=True)
        self.thread.start()

    def _ask(self) -> None:
        try:
            self.answer = self.bridge.ask(self.req)
        except BaseException as exc:  # noqa: BLE001 - handed to the test
            self.error = exc

    def result(self, timeout: float = 10.0) -> PersonAnswer:
        self.thread.join(timeout)
        assert not self.thread.is_alive(), "the learner's thread is still waiting"
        if self.error is not None:
            raise self.error
        assert self.answer is not None
        return self.answer


@contextmanager
def serving(env: Any, **bridge_options: Any) -> Iterator[tuple[Bridge, TeachServer]]:
    bridge = Bridge(env, **bridge_options)
    server = TeachServer(bridge).start()
    try:
        yield bridge, server
    finally:
        server.stop()


def call(
    url: str,
    body: Any = None,
    *,
    raw: bytes | None = None,
    ctype: str = "application/json",
    headers: dict | None = None,
) -> tuple[int, dict, dict]:
    """(status, JSON answer, headers) of a GET (no body) or a POST (``body`` as JSON, or ``raw`` bytes)."""
    data = raw if raw is not None else None if body is None else json.dumps(body).encode()
    req = urllib.request.Request(url, data=data, headers={"Content-Type": ctype, **(headers or {})})
    try:
        with urllib.request.urlopen(req, timeout=10) as resp:
            return resp.status, json.loads(resp.read()), dict(resp.headers)
    except urllib.error.HTTPError as err:
        with err:
            return err.code, json.loads(err.read()), dict(err.headers)


def wait_pending(server: TeachServer, request_id: int, timeout: float = 5.0) -> dict:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        _, state, _ = call(server.url + "api/state")
        if state["pending"] is not None and state["pending"]["request_id"] == request_id:
            return state["pending"]
        time.sleep(0.02)
    raise AssertionError(f"request {request_id} never pending")


def movement(index: int, kind: str, value: tuple[float, ...]) -> SimpleNamespace:
    """A stand-in for the run's ``movement`` event (what :meth:`Bridge.emit` reads of it)."""
    return SimpleNamespace(TOPIC="movement", index=index, kind=kind, value=value)


# ----- the world the page draws ------------------------------------------------------------------------------
def test_world_view_names_the_tabletop_parameters_and_gives_the_arm(env):
    view = world_view(env)
    assert json.loads(json.dumps(view, allow_nan=False)) == view
    labels = [p["label"] for p in view["parameters"]]
    assert labels[:3] == ["shoulder mid-way", "shoulder end", "shoulder end speed"]
    assert labels[3:9] == [f"{j} {w}" for j in ("elbow", "wrist") for w in ("mid-way", "end", "end speed")]
    assert labels[9] == "release time" and view["policy_dim"] == 10
    assert [g["name"] for g in view["groups"]] == ["shoulder", "elbow", "wrist", "release"]
    assert view["arm"]["link_lengths"] == [0.5, 0.35, 0.25]
    assert {s["name"]: (s["low"][1], s["high"][1]) for s in view["spaces"]} == {
        "throw": (0.5, 8.0),
        "place": (0.25, 1.0),
    }
    assert all(p["hint"] for p in view["parameters"]) and view["tips"]
    assert world_view(env) == view


def test_world_view_of_another_environment():
    other = SimpleNamespace(
        name="pendulum", policy_dim=3, spaces=(OutcomeSpace("swing", ("height_m",), (0.0,), (1.0,)),)
    )
    view = world_view(other)
    assert [p["label"] for p in view["parameters"]] == ["parameter 0", "parameter 1", "parameter 2"]
    assert view["arm"] is None and view["spaces"] == [
        {"name": "swing", "labels": ["height_m"], "low": [0.0], "high": [1.0]}
    ]


# ----- the API -------------------------------------------------------------------------------------------------
def test_the_page_and_its_files_are_served(env):
    with serving(env) as (_, server):
        with urllib.request.urlopen(server.url, timeout=10) as resp:
            html = resp.read().decode()
            assert resp.headers["Content-Type"].startswith("text/html")
        for control in ("preview", "submit", "skip", "random", "reset", "request-words", "status", "table"):
            assert f'id="{control}"' in html
        assert "http" not in html.replace(server.url, "")  # nothing fetched from elsewhere
        with urllib.request.urlopen(server.url + "static/teach.js", timeout=10) as resp:
            assert resp.headers["Content-Type"].startswith("text/javascript") and b"/api/state" in resp.read()
        status, world, headers = call(server.url + "api/world")
        assert status == 200 and world == world_view(env) and headers["cache-control"] == "no-store"
        for path in ("static/person.py", "static/..%2Fperson.py", "api/nothing"):
            status, body, _ = call(server.url + path)
            assert status == 404 and body["error"]
        status, body, _ = call(server.url + "api/state", headers={"Host": "attacker.example"})
        assert status == 400 and "127.0.0.1" in body["error"]


def test_a_demonstration_through_the_api(env):
    policy = [0.2, -0.4, 0.5, 0.1, 0.3, -0.6, -0.2, 0.7, 0.0, 0.4]
    with serving(env, answer_timeout=30) as (bridge, server):
        asker = Asker(bridge, request(0))
        pending = wait_pending(server, 0)
        assert pending["words"] == request(0).words() and pending["goal"] == [0.5, 2.0]
        bad = {
            "length": ([0.1] * 11, "shape (10,)"),
            "NaN string": ([0.1] * 9 + ["NaN"], "item 9 is a JSON string"),
            "null": ([0.1] * 9 + [None], "item 9 is a JSON null"),
            "range": ([0.1] * 9 + [2.0], "[-1, 1]"),
            "not an array": ({"a": 1}, "array of numbers"),
        }
        for what, (pol, says) in bad.items():
            for route in ("preview", "answer"):
                status, body, _ = call(server.url + f"api/{route}", {"request_id": 0, "policy": pol})
                assert status == 400 and says in body["error"] and "\n" not in body["error"], (what, route, body)
        status, body, _ = call(server.url + "api/preview", {"request_id": 1, "policy": policy})
        assert status == 400 and "not the pending one" in body["error"]
        assert wait_pending(server, 0)["previews"] == 0  # nothing recorded

        status, shown, headers = call(server.url + "api/preview", {"request_id": 0, "policy": policy})
        assert status == 200 and headers["cache-control"] == "no-store"
        expected = env.execute(np.asarray(policy), None, trace=True)
        assert shown["kind"] == expected.kind and shown["value"] == list(expected.value)
        assert np.allclose(shown["trace"]["ball"][-1], expected.trace.ball[-1], atol=1e-4)
        assert len(shown["trace"]["joints"][0]) == 4 and wait_pending(server, 0)["previews"] == 1

        status, body, _ = call(server.url + "api/answer", {"request_id": 0, "policy": policy})
        assert status == 200 and body["answer"] == "demonstration"
        got = asker.result()
        assert got.answer == "demonstration" and got.policy == tuple(policy) and got.response_time > 0
        assert got.kind == expected.kind and got.outcome == env.execute(np.asarray(policy), None).value
        assert [p.policy for p in got.previews] == [tuple(policy)]
        status, body, _ = call(server.url + "api/answer", {"request_id": 0, "policy": policy})
        assert status == 400 and body["error"] == "no request is pending"


@pytest.mark.parametrize("body", [{"request_id": 0}, {"request_id": 0, "policy": None}])
def test_a_skip_through_the_api(env, body):
    with serving(env, answer_timeout=30) as (bridge, server):
        asker = Asker(bridge, request(0, "emulation", "place", (0.1, 0.6)))
        wait_pending(server, 0)
        status, answer, _ = call(server.url + "api/answer", body)
        assert status == 200 and answer["answer"] == "skip"
        got = asker.result()
        assert got.answer == "skip" and got.policy == () and got.previews == ()


@pytest.mark.parametrize(
    ("raw", "ctype", "status", "says"),
    [
        (b"policy=1", "application/json", 400, "not valid JSON"),
        (b"", "application/json", 400, "empty"),
        (b"[0, 1]", "application/json", 400, "must be a JSON object, got a JSON array"),
        (b'{"request_id": 0, "policy": [NaN]}', "application/json", 400, "NaN is not a number in JSON"),
        (b'{"request_id": 0, "policy": [0], "eval": "1"}', "application/json", 400, "unknown field(s) 'eval'"),
        (b'{"policy": [0]}', "application/json", 400, "request_id is missing"),
        (b"\xff\xfe", "application/json", 400, "not UTF-8"),
        (b"[" * 40000 + b"]" * 40000, "application/json", 413, "bytes"),
        (b'{"request_id": 0, "policy": null}', "text/plain", 415, "application/json"),
    ],
    ids=["not json", "empty", "array", "NaN", "unknown field", "no request_id", "not utf-8", "too large", "text/plain"],
)
def test_bodies_the_server_refuses(env, raw, ctype, status, says):
    with serving(env, answer_timeout=30) as (bridge, server):
        asker = Asker(bridge, request(0))
        wait_pending(server, 0)
        for route in ("preview", "answer"):
            got, body, _ = call(server.url + f"api/{route}", raw=raw, ctype=ctype)
            assert got == status and says in body["error"] and "\n" not in body["error"], (route, body)
        assert wait_pending(server, 0)["previews"] == 0
        call(server.url + "api/answer", {"request_id": 0})
        assert asker.result().answer == "skip"


def test_deep_nesting_within_the_size_limit_is_refused(env):
    with serving(env) as (_, server):
        depth = MAX_BODY // 2 - 10
        status, body, _ = call(server.url + "api/preview", raw=b"[" * depth + b"]" * depth)
        assert status == 400 and "JSON" in body["error"]


def test_state_sends_only_the_new_outcomes(env):
    with serving(env) as (bridge, server):
        for i in range(3):
            bridge.emit(movement(i, "throw" if i % 2 else "place", (0.1 * i, 0.5 + i)))
        status, state, _ = call(server.url + "api/state?since=2")
        assert status == 200 and state["outcomes_from"] == 2 and state["outcomes"] == [["place", [0.2, 2.5]]]
        assert state["pending"] is None and state["status"] == "running" and state["movements"] == 3
        for since in ("-1", "abc", "1.5", "%C2%B2"):
            status, body, _ = call(server.url + f"api/state?since={since}")
            assert status == 400 and "since" in body["error"]
        bridge.close()
        assert call(server.url + "api/state")[1]["status"] == "finished"


def test_no_request_pending(env):
    with serving(env) as (_, server):
        status, body, _ = call(server.url + "api/preview", {"request_id": 0, "policy": list(THROW)})
        assert status == 400 and body["error"] == "no request is pending"


def test_stopping_the_server_stops_a_pending_request(env):
    with serving(env, answer_timeout=30) as (bridge, server):
        asker = Asker(bridge, request(0))
        wait_pending(server, 0)
        server.stop()
        with pytest.raises(TeachingStopped, match="server stopped"):
            asker.result()
        server.stop()  # idempotent


def test_a_busy_port_is_a_clear_error(env):
    with serving(env) as (bridge, server):
        with pytest.raises(OSError, match=f"cannot listen on 127.0.0.1:{server.port}"):
            TeachServer(bridge, port=server.port).start()
        assert call(server.url + "api/state")[0] == 200


# ----- the page, in a browser ----------------------------------------------------------------------------------
SET_SLIDER = "(el, v) => { el.value = v; el.dispatchEvent(new Event('input', { bubbles: true })); }"


def _chromium() -> str | None:
    for cand in (os.environ.get("SGIM_REPRO_CHROMIUM"), "chromium", "chromium-browser"):
        if cand and (path := shutil.which(cand)):
            return path
    return None


@pytest.fixture
def browser():
    """A headless Chromium driven by Playwright; the test is skipped without either, or where the machine's
    Chromium does not start (an environment's problem, named in the skip reason, not the page's)."""
    try:
        from playwright.sync_api import Error as PlaywrightError
        from playwright.sync_api import sync_playwright
    except ImportError:
        pytest.skip("Playwright is not installed (pip install playwright; it drives the system Chromium)")
    executable = _chromium()
    if executable is None:
        pytest.skip("no Chromium executable on PATH (apt-get install -y chromium, or set SGIM_REPRO_CHROMIUM)")
    with sync_playwright() as pw:
        try:
            chrome = pw.chromium.launch(
                executable_path=executable, headless=True, args=["--no-sandbox", "--disable-dev-shm-usage"]
            )
        except PlaywrightError as exc:
            pytest.skip(f"{executable} does not start here: {str(exc).strip().splitlines()[0]}")
        try:
            yield chrome
        finally:
            chrome.close()


def _xy(text: str) -> np.ndarray:
    return np.array([float(v) for v in text.split(",")])


def test_a_person_teaches_through_the_page(env, browser):
    """Demonstrate with the sliders, Preview and Submit; skip with Skip; close the page with a request pending."""
    goal = env.execute(np.asarray(THROW), None).value
    rng = np.random.default_rng(0)
    with serving(env, answer_timeout=60, page_timeout=2) as (bridge, server):
        for i in range(300):  # the learner's movements so far, drawn as dots
            o = env.execute(rng.uniform(-1, 1, 10), None)
            bridge.emit(movement(i, o.kind, o.value))
        page = browser.new_page(viewport={"width": 1280, "height": 900})
        problems: list[str] = []  # the page's uncaught errors and console errors (a CSP refusal is one)
        page.on("pageerror", lambda exc: problems.append(str(exc)))
        page.on("console", lambda msg: problems.append(msg.text) if msg.type == "error" else None)
        try:
            first = Asker(bridge, request(0, "mimicry", "throw", goal))
            start = time.monotonic()
            page.goto(server.url)
            words = page.locator("#request-words[data-request-id='0']")
            words.wait_for()
            assert words.inner_text() == request(0).words()
            for i, v in enumerate(THROW):
                page.locator(f"#slider-{i}").evaluate(SET_SLIDER, f"{v:.2f}")
            page.click("#preview")
            outcome = page.locator("#outcome", has_text="Preview: ")
            outcome.wait_for()
            assert "a throw" in outcome.inner_text() and "0.00 m from the goal" in outcome.inner_text()
            canvas = page.locator("#table[data-animating='0'][data-landed]")  # the animation over
            canvas.wait_for()
            landed, marked = _xy(canvas.get_attribute("data-landed")), _xy(canvas.get_attribute("data-goal"))
            assert np.abs(landed - marked).max() < 1.0, (landed, marked)  # the physics' ball where the goal is drawn
            if os.environ.get("SGIM_REPRO_SCREENSHOTS") == "1":
                SCREENSHOT.parent.mkdir(parents=True, exist_ok=True)
                page.screenshot(path=str(SCREENSHOT))
            page.click("#submit")
            got = first.result()
            took = time.monotonic() - start
            assert got.answer == "demonstration" and got.policy == THROW and got.outcome == goal
            assert [p.policy for p in got.previews] == [THROW]
            page.locator("#outcome.sent").wait_for()
            print(f"first demonstration through the page: {took:.2f} s from load to submit, {len(THROW) + 2} actions")
            assert page.locator("#error").inner_text() == ""

            second = Asker(bridge, request(1, "emulation", "place", (0.2, 0.6)))
            page.locator("#request-words[data-request-id='1']").wait_for()
            page.click("#skip")
            assert second.result().answer == "skip"

            third = Asker(bridge, request(2, "teacher"))
            page.locator("#request-words[data-request-id='2']").wait_for()
            assert problems == []
        finally:
            page.close()
        closed = time.monotonic()
        with pytest.raises(TeachingStopped, match="page was closed"):
            third.result(timeout=10)
        assert time.monotonic() - closed < 5


#: Place goals (angle rad, distance m) spread over the place space, and how near the dragged place must stop.
#: Measured (36 goals at 9 angles, -115..115 degrees, x 4 distances, 0.3..0.95 m; 8 for a mirrored body): the
#: ball stops at most 4.6 mm from the goal (mean 2.3 mm). Of that, the sliders' grid (0.01) puts the end
#: posture's hand up to 3.4 mm off the pointer, the servo still lags the end posture by up to 1.8 mm when the
#: hand lets go at T, and the ball slides under 0.2 mm (it leaves the hand at under 0.04 m/s). 15 mm leaves room
#: for a browser that rounds the pointer to whole pixels (0.7 px, 3.4 mm at this page's scale) and then some.
PLACE_GOALS = ((-1.9, 0.4), (-0.7, 0.85), (0.3, 0.3), (1.2, 0.65), (2.0, 0.95))
PLACE_TOLERANCE = 0.015
CANVAS_ORIGIN = "el => { const r = el.getBoundingClientRect(); return [r.left + el.clientLeft, r.top + el.clientTop]; }"
SLIDERS = "() => [...document.querySelectorAll('#sliders input[type=range]')].map((el) => Number(el.value))"


def _table_point(goal: tuple[float, float]) -> np.ndarray:
    return goal[1] * np.array([np.cos(goal[0]), np.sin(goal[0])])


@pytest.mark.parametrize(
    ("mirror", "goals"), [(False, PLACE_GOALS), (True, PLACE_GOALS[1::2])], ids=["learner", "mirrored"]
)
def test_dragging_the_hand_places_the_ball_at_the_goal(env, browser, mirror, goals):
    """Drag on the table to a place goal's marker: the sliders become a place (end speeds 0, the release at the
    end, mid-way angles half the end ones) whose hand ends there, the dashed arm following the pointer; Preview
    stops the ball at the goal; Submit sends the sliders. Out of reach, the arm stretches towards the pointer."""
    from sgim_repro.env.tabletop import ArmBody, TabletopArm

    arm = TabletopArm(env.config, ArmBody(mirror=mirror)) if mirror else env
    release = world_view(arm)["arm"]["release_at_end"]
    with serving(arm, answer_timeout=60) as (bridge, server):
        page = browser.new_page(viewport={"width": 1280, "height": 900})
        problems: list[str] = []
        page.on("pageerror", lambda exc: problems.append(str(exc)))
        page.on("console", lambda msg: problems.append(msg.text) if msg.type == "error" else None)
        try:
            page.goto(server.url)
            table = page.locator("#table")
            for i, goal in enumerate(goals):
                asker = Asker(bridge, request(i, "mimicry", "place", goal))
                page.locator(f"#request-words[data-request-id='{i}']").wait_for()
                marked = _xy(page.locator("#table[data-goal]").get_attribute("data-goal"))
                origin = np.array(table.evaluate(CANVAS_ORIGIN))
                centre = np.full(2, table.evaluate("el => el.clientWidth") / 2)  # the shoulder
                page.mouse.move(*(origin + centre + (marked - centre) / 2))  # half-way to the goal, the arm at rest
                page.mouse.down()
                page.mouse.move(*(origin + marked + [30, -20]), steps=4)
                assert table.get_attribute("data-dragging") == "1"
                hand = _xy(table.get_attribute("data-hand"))
                assert np.abs(hand - marked - [30, -20]).max() < 2.0, hand  # the dashed arm follows the pointer
                page.mouse.move(*(origin + marked), steps=4)
                page.mouse.up()
                assert table.get_attribute("data-dragging") == "0"
                sliders = tuple(page.evaluate(SLIDERS))
                assert sliders[2::3] == (0.0, 0.0, 0.0) and sliders[9] == release, sliders  # still, at the end
                mids, ends = sliders[0:9:3], sliders[1:9:3]
                assert all(abs(m - e / 2) <= 0.005 + 1e-9 for m, e in zip(mids, ends, strict=True)), sliders
                page.click("#preview")
                page.locator("#outcome", has_text="Preview: a place").wait_for()
                page.click("#submit")
                got = asker.result()
                page.locator("#outcome.sent").wait_for()
                (shown,) = got.previews
                assert got.answer == "demonstration" and got.policy == shown.policy == sliders
                assert got.kind == shown.kind == "place"
                off = float(np.linalg.norm(_table_point(got.outcome) - _table_point(goal)))
                print(
                    f"dragged to {goal} ({'mirrored' if mirror else 'learner'}): the ball stops {off * 1000:.1f} mm away"
                )
                assert off < PLACE_TOLERANCE, (goal, got.outcome, off)

            # out of reach, 1.6 m away at 40 degrees to the left: the arm stretches out towards the pointer
            scale = np.linalg.norm(marked - centre) / goals[-1][1]  # px per m

            def on_canvas(p: np.ndarray) -> np.ndarray:  # the page's canvasPoint()
                return centre - scale * p[::-1]

            assert np.abs(on_canvas(_table_point(goals[-1])) - marked).max() < 0.2
            page.mouse.move(*(origin + marked))
            page.mouse.down()
            page.mouse.move(*(origin + on_canvas(_table_point((0.7, 1.6)))), steps=4)
            hand = _xy(table.get_attribute("data-hand"))
            page.mouse.up()
            stretched = on_canvas(_table_point((0.7, sum(env.config.link_lengths))))
            assert np.abs(hand - stretched).max() < 0.01 * scale, (hand, stretched)
            assert page.locator("#error").inner_text() == "" and problems == []
        finally:
            page.close()


# ----- a whole taught run: the command, the page in a browser, the record, the replay ---------------------------
def _teach(tmp_path: Path, seed: int, movements: int) -> tuple[Any, str]:
    """``sgim-repro teach`` started as a person starts it (the SGIM-ACTS learner, the person its only teacher), and
    the page's address it prints."""
    import subprocess
    import sys

    cli = Path(sys.executable).with_name("sgim-repro")
    args = [str(cli), "teach", "--person", "only", "--seed", str(seed), "--movements", str(movements), "--port", "0"]
    args += ["--no-open", "--out", str(tmp_path / "runs"), "--answer-timeout", "60", "--page-timeout", "2", "-q"]
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    line = proc.stderr.readline()
    assert "the page is at " in line, line + proc.stderr.read()
    return proc, line.split("the page is at ", 1)[1].split()[0]


def _answer(page: Any, k: int, skip: bool) -> str:
    """Answer request ``k`` on the page as a person does: Random, Preview, Submit (or Skip); its request."""
    words = page.locator(f"#request-words[data-request-id='{k}']")
    words.wait_for(timeout=20_000)
    text = words.inner_text()
    if skip:
        page.click("#skip")
    else:
        page.click("#random")
        page.click("#preview")
        page.locator("#outcome", has_text="Preview: ").wait_for()
        page.click("#submit")
        page.locator("#outcome.sent").wait_for()
    return text


def test_a_taught_run_through_the_page_is_recorded_and_replayed_identically(browser, tmp_path):
    """The browser plays the person of a whole `sgim-repro teach` run: it answers every request (mimicry and
    emulation) with the sliders, Preview and Submit, skips one; the archive holds each request, preview and answer,
    and `verify` replays the run with no person to the same bytes."""
    import subprocess
    import sys

    from playwright.sync_api import TimeoutError as PlaywrightTimeout

    from sgim_repro.archive.reader import read_archive

    proc, url = _teach(tmp_path, seed=0, movements=60)
    page = browser.new_page(viewport={"width": 1280, "height": 900})
    asked = []
    try:
        page.goto(url)
        k = 0
        while proc.poll() is None:
            try:
                asked.append(_answer(page, k, skip=k == 1))
            except PlaywrightTimeout:  # no further request: the run is over
                if proc.poll() is None and "over" not in page.locator("#status").inner_text():
                    raise
                break
            k += 1
    finally:
        page.close()
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err
    (run_dir,) = (tmp_path / "runs").iterdir()
    arc = read_archive(run_dir / "events.mcap")
    counts = arc.counts()
    answers = [a.answer for a in arc.decoded("teach_answer")]
    assert arc.complete and counts["teach_request"] == len(answers) == len(asked) >= 3
    assert answers[1] == "skip" and answers.count("demonstration") == len(answers) - 1
    assert counts["teach_preview"] == len(answers) - 1 and counts["demonstration"] == len(answers) - 1
    assert {r.request for r in arc.decoded("teach_request")} == {"mimicry", "emulation"}  # a few of each kind
    print(
        f"taught through the page: {len(answers)} requests ({answers.count('demonstration')} answered, 1 skipped); "
        f"events {counts}"
    )
    assert f"{len(answers)} request(s) to the person: {len(answers) - 1} answered, 1 skipped" in out
    cli = Path(sys.executable).with_name("sgim-repro")
    res = subprocess.run([str(cli), "verify", str(run_dir)], capture_output=True, text=True)
    assert res.returncode == 0 and res.stdout.startswith("identical:"), res.stdout + res.stderr


def test_a_taught_run_whose_page_is_closed_mid_request_is_a_flagged_prefix(browser, tmp_path):
    import subprocess
    import sys

    from sgim_repro.archive.reader import read_archive

    proc, url = _teach(tmp_path, seed=1, movements=200)
    page = browser.new_page()
    try:
        page.goto(url)
        _answer(page, 0, skip=False)
        page.locator("#request-words[data-request-id='1']").wait_for(timeout=20_000)
    finally:
        page.close()  # with request 1 pending
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 2 and "the teaching page was closed" in err and "flagged incomplete" in err
    (run_dir,) = (tmp_path / "runs").iterdir()
    arc = read_archive(run_dir / "events.mcap")
    assert not arc.complete and arc.events()[-1].TOPIC == "teach_request"
    assert arc.count("teach_request") == 2 and arc.count("teach_answer") == 1
    cli = Path(sys.executable).with_name("sgim-repro")
    res = subprocess.run([str(cli), "verify", str(run_dir)], capture_output=True, text=True)
    assert "the record left pending" in res.stdout, res.stdout + res.stderr
