"""A person as a teacher, without a browser: the learner's side of ``sgim-repro teach`` (requests, answers, the
record, the replay by ``verify``). The page and its server: tests/test_teach_page.py."""

from __future__ import annotations

import dataclasses
import threading

import numpy as np
import pytest

from sgim_repro.archive.reader import read_archive
from sgim_repro.archive.tables import tables
from sgim_repro.archive.verify import verify
from sgim_repro.config import ConfigError
from sgim_repro.experiment import RunConfig, run, with_person
from sgim_repro.run_dirs import run_to_dir
from sgim_repro.teach.person import (
    Bridge,
    PersonAnswer,
    PersonRequest,
    PersonTeacher,
    Preview,
    TeachError,
    TeachingStopped,
)


class Scripted:
    """A person who answers by a script: demonstration, skip, no answer, in turn; each after one preview. The
    demonstrations are teacher 1's own movements, executed here (as the page's server would)."""

    def __init__(self, world, stop_at: int | None = None) -> None:
        self.env, self.demos, self.stop_at = world.env, world.teachers[0].demos, stop_at
        self.asked: list[PersonRequest] = []

    def ask(self, req: PersonRequest) -> PersonAnswer:
        self.asked.append(req)
        if self.stop_at is not None and req.request_id == self.stop_at:
            raise TeachingStopped("the page was closed")
        pol = tuple(self.demos[req.request_id % len(self.demos)].policy)
        o = self.env.execute(np.asarray(pol), None)
        pv = (Preview(pol, o.kind, tuple(o.value), 1.25),)
        what = ("demonstration", "skip", "no answer")[req.request_id % 3]
        if what == "demonstration":
            return PersonAnswer(what, pol, o.kind, tuple(o.value), 2.5 + req.request_id, pv)
        return PersonAnswer(what, response_time=300.0 if what == "no answer" else 0.75, previews=pv)


CFG = RunConfig(algorithm="mimicry-4", movements=120, person="beside")


def test_a_taught_run_records_every_request_preview_and_answer(world, tmp_path):
    person = Scripted(world)
    taught = with_person(world, CFG, PersonTeacher(person))
    assert len(taught.teachers) == 4 and taught.teachers[:3] == world.teachers
    summary = run_to_dir(CFG, 0, tmp_path, world=taught)
    arc = read_archive(summary.path / "events.mcap")
    assert arc.complete
    n = len(person.asked)
    assert n >= 6  # mimicry-4 asks the person every episode
    counts = arc.counts()
    assert counts["teach_request"] == counts["teach_answer"] == counts["teach_preview"] == n
    answers = arc.decoded("teach_answer")
    assert [a.answer for a in answers] == [("demonstration", "skip", "no answer")[i % 3] for i in range(n)]
    assert counts["demonstration"] == sum(a.answer == "demonstration" for a in answers)
    demos = arc.decoded("demonstration")
    assert all(d.teacher == 4 and d.request == "mimicry" for d in demos)
    assert [d.index for d in demos] == [a.request_id for a in answers if a.answer == "demonstration"]
    first = answers[0]
    assert first.response_time == 2.5 and demos[0].policy == first.policy and demos[0].outcome == first.outcome
    # the run's tables are those of any run (the person's demonstrations among them)
    t = tables([summary.path / "events.mcap"])
    assert t["demonstrations"].height == len(demos) and set(t["demonstrations"]["teacher"]) == {4}
    # an episode without a demonstration still moves: the budget is spent
    assert t["movements"].height == CFG.movements


def test_verify_replays_a_taught_run_from_its_answers_with_no_person(world, tmp_path):
    taught = with_person(world, CFG, PersonTeacher(Scripted(world)))
    summary = run_to_dir(CFG, 1, tmp_path, world=taught)
    res = verify(summary.path)
    assert res.identical, res.first_difference
    assert res.archived_sha256 == res.rerun_sha256


def test_a_run_stopped_with_a_request_pending_is_a_prefix_that_verify_replays(world, tmp_path):
    taught = with_person(world, CFG, PersonTeacher(Scripted(world, stop_at=4)))
    with pytest.raises(TeachingStopped):
        run_to_dir(CFG, 2, tmp_path, world=taught)
    (d,) = [p for p in tmp_path.iterdir() if p.is_dir()]
    path = d / "events.mcap"
    arc = read_archive(path)
    assert not arc.complete and "TeachingStopped: the page was closed" in arc.metadata["interrupted"]["error"]
    counts = arc.counts()
    assert counts["teach_request"] == 5 and counts["teach_answer"] == 4
    assert arc.events()[-1].TOPIC == "teach_request"
    res = verify(path)
    assert not res.identical  # an incomplete record never verifies as identical ...
    assert res.first_difference["topic"] == "(end)"  # ... but every one of its events was replayed the same
    assert "ending with the request the record left pending" in res.first_difference["rerun"]


def test_a_replay_that_asks_otherwise_than_the_record_is_named(world, tmp_path):
    taught = with_person(world, CFG, PersonTeacher(Scripted(world)))
    summary = run_to_dir(CFG, 3, tmp_path, world=taught)
    arc = read_archive(summary.path / "events.mcap")
    from sgim_repro.teach.person import RecordedPerson

    rec = RecordedPerson(arc.decoded("teach_request"), arc.decoded("teach_answer"), arc.decoded("teach_preview"))
    r0 = arc.decoded("teach_request")[0]
    same = PersonRequest(0, r0.episode, r0.movements_before, r0.teacher, r0.request, r0.kind, tuple(r0.goal))
    assert rec.ask(same).answer == "demonstration"
    with pytest.raises(TeachError, match="the replay's request 0"):
        rec.ask(PersonRequest(0, r0.episode, r0.movements_before + 1, 4, "mimicry", r0.kind, tuple(r0.goal)))


def test_a_person_config_needs_a_person_and_a_person_needs_the_config(world):
    with pytest.raises(ConfigError, match="sgim-repro teach"):
        run(CFG, 0, _Null(), world=world)
    taught = with_person(world, CFG, PersonTeacher(Scripted(world)))
    with pytest.raises(ConfigError, match="has a person teacher"):
        run(RunConfig(algorithm="mimicry-1", movements=10), 0, _Null(), world=taught)
    with pytest.raises(ConfigError, match="'only' or 'beside'"):
        with_person(world, RunConfig(), PersonTeacher(Scripted(world)))
    only = with_person(world, RunConfig(algorithm="mimicry-1", person="only"), PersonTeacher(Scripted(world)))
    assert len(only.teachers) == 1


def test_default_runs_are_byte_for_byte_what_they_were(world, tmp_path):
    """A run without a person registers no teaching channel (they are on demand): the record is unchanged."""
    from mcap.reader import make_reader

    summary = run_to_dir(RunConfig(algorithm="sgim-acts", movements=60), 0, tmp_path, world=world)
    with open(summary.path / "events.mcap", "rb") as f:
        topics = {c.topic for c in make_reader(f).get_summary().channels.values()}
    assert not {t for t in topics if t.startswith("teach")}


class _Null:
    def emit(self, event) -> None:
        pass

    def close(self) -> None:
        pass


# ----- the Bridge: waiting, timing out, a closed page -----------------------------------------------------------
class Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


REQ = PersonRequest(0, 3, 40, 4, "mimicry", "place", (0.5, 0.7))


def _ask_in_thread(bridge: Bridge, req: PersonRequest = REQ) -> tuple[threading.Thread, dict]:
    out: dict = {}

    def target() -> None:
        try:
            out["answer"] = bridge.ask(req)
        except BaseException as exc:  # noqa: BLE001 - handed to the test
            out["error"] = exc

    th = threading.Thread(target=target, daemon=True)
    th.start()
    for _ in range(500):
        if bridge.state()["pending"] is not None:
            break
        threading.Event().wait(0.01)
    return th, out


def test_an_unanswered_request_ends_as_no_answer_after_its_timeout(world):
    clock = Clock()
    bridge = Bridge(world.env, answer_timeout=30.0, page_timeout=1e9, clock=clock)
    th, out = _ask_in_thread(bridge)
    assert bridge.state()["pending"]["words"].startswith("Show me a movement")
    clock.t = 29.0
    threading.Event().wait(0.5)
    assert th.is_alive()  # 29 s: still waiting
    clock.t = 30.0
    th.join(5)
    a = out["answer"]
    assert a.answer == "no answer" and a.response_time == 30.0 and a.policy == ()


def test_a_page_that_stops_polling_stops_the_run_and_one_never_opened_does_not(world):
    clock = Clock()
    bridge = Bridge(world.env, answer_timeout=1e9, page_timeout=10.0, clock=clock)
    th, out = _ask_in_thread(bridge)  # its polls are the page's: seen at t = 0
    clock.t = 9.0
    threading.Event().wait(0.5)
    assert th.is_alive()
    clock.t = 10.5
    th.join(5)
    assert isinstance(out["error"], TeachingStopped) and "request 0 pending" in str(out["error"])
    quiet = Bridge(world.env, answer_timeout=50.0, page_timeout=10.0, clock=(c := Clock()))
    t2, o2 = threading.Thread(target=lambda: o2.update(a=quiet.ask(REQ)), daemon=True), {}
    t2.start()
    threading.Event().wait(0.3)
    c.t = 20.0  # no page ever polled: the page timeout does not apply, the answer timeout does
    threading.Event().wait(0.5)
    assert t2.is_alive()
    c.t = 50.0
    t2.join(5)
    assert o2["a"].answer == "no answer"


def test_answers_are_checked_before_anything_is_recorded(world):
    bridge = Bridge(world.env, answer_timeout=60.0, page_timeout=1e9)
    with pytest.raises(TeachError, match="no request is pending"):
        bridge.answer(0, [0.0] * 10)
    th, out = _ask_in_thread(bridge)
    for bad, why in (
        ([0.0] * 11, "shape"),
        ([0.0] * 9 + [2.0], r"\[-1, 1\]"),
        ([0.0] * 9 + [float("nan")], "non-finite"),
        (["x"] * 10, "numbers"),
    ):
        with pytest.raises(TeachError, match=why):
            bridge.preview(0, bad)
        with pytest.raises(TeachError, match=why):
            bridge.answer(0, bad)
    with pytest.raises(TeachError, match="not the pending one"):
        bridge.answer(1, [0.0] * 10)
    with pytest.raises(TeachError, match="not the pending one"):
        bridge.answer(True, [0.0] * 10)
    assert bridge.state()["pending"]["previews"] == 0  # nothing recorded so far
    pol = [0.1] * 10
    shown = bridge.preview(0, pol)
    assert shown["trace"]["joints"] and shown["kind"] in ("throw", "place")
    bridge.answer(0, pol)
    th.join(5)
    a = out["answer"]
    o = world.env.execute(np.asarray(pol), None)
    assert a.answer == "demonstration" and a.policy == tuple(pol) and a.outcome == tuple(o.value)
    assert len(a.previews) == 1 and a.previews[0].value == tuple(o.value)


def test_the_teaching_recipe_reads_a_taught_run(world, tmp_path):
    import subprocess
    import sys
    from pathlib import Path

    taught = with_person(world, CFG, PersonTeacher(Scripted(world)))
    summary = run_to_dir(CFG, 4, tmp_path, world=taught)
    script = Path(__file__).resolve().parents[1] / "examples" / "teaching_session.py"
    out = subprocess.run(
        [sys.executable, "-P", str(script), str(summary.path), "--bin", "50", "--out", str(tmp_path / "o")],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    import polars as pl

    rows = pl.read_csv(tmp_path / "o" / "teaching_requests.csv")
    arc = read_archive(summary.path / "events.mcap")
    assert rows.height == arc.count("teach_request") and f"{rows.height} requests to the person" in out
    want = [("demonstration", "skip", "no answer")[i % 3] for i in range(rows.height)]
    assert rows["answer"].to_list() == want
    over = pl.read_csv(tmp_path / "o" / "teaching_over_time.csv")
    assert over["requests"].sum() == rows.height and set(over["bin"]) <= set(range(0, CFG.movements, 50))


def test_a_sessions_demonstrations_teach_later_runs(world, tmp_path):
    from sgim_repro.teach.person import teacher_from_answers

    taught = with_person(world, CFG, PersonTeacher(Scripted(world)))
    summary = run_to_dir(CFG, 5, tmp_path, world=taught)
    answers = read_archive(summary.path / "events.mcap").decoded("teach_answer")
    teacher = teacher_from_answers(answers, "alice")
    given = [a for a in answers if a.answer == "demonstration"]
    assert [d.policy for d in teacher.demos] == [a.policy for a in given] and teacher.name == "alice"
    later = dataclasses.replace(world, teachers=(teacher,))
    cfg = RunConfig(algorithm="mimicry-1", movements=40)
    run_to_dir(cfg, 0, tmp_path / "later", world=later)
    (d,) = (tmp_path / "later").iterdir()
    demos = read_archive(d / "events.mcap").decoded("demonstration")
    assert demos and {tuple(x.policy) for x in demos} <= {a.policy for a in given}
    with pytest.raises(TeachError, match="no demonstration"):
        teacher_from_answers([a for a in answers if a.answer != "demonstration"])


def test_the_pages_teacher_of_later_runs_runs(world, tmp_path):
    """docs/teach.md's import-path world, as written, teaches a later run with a session's demonstrations."""
    import re
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    code = re.findall(r"```python\n(.*?)```", (root / "docs" / "teach.md").read_text(), flags=re.S)[0]
    (tmp_path / "my_world.py").write_text(code)
    taught = with_person(world, CFG, PersonTeacher(Scripted(world)))
    summary = run_to_dir(CFG, 6, tmp_path / "runs", world=taught)
    summary.path.rename(tmp_path / "runs" / "alice")
    cli = Path(sys.executable).with_name("sgim-repro")
    args = [str(cli), "run", "-a", "mimicry-4", "--env", "my_world:make", "--movements", "30", "--out", "out", "-q"]
    subprocess.run(args, cwd=tmp_path, check=True, capture_output=True, text=True)
    (d,) = (tmp_path / "out").iterdir()
    demos = read_archive(d / "events.mcap").decoded("demonstration")
    given = {a.policy for a in read_archive(tmp_path / "runs" / "alice" / "events.mcap").decoded("teach_answer")}
    assert demos and all(x.teacher == 4 and tuple(x.policy) in given for x in demos)


class Slow(Scripted):
    """Every request answered with a demonstration after ``seconds``."""

    def __init__(self, world, seconds: float) -> None:
        super().__init__(world)
        self.seconds = seconds

    def ask(self, req: PersonRequest) -> PersonAnswer:
        self.asked.append(req)
        pol = tuple(self.demos[req.request_id % len(self.demos)].policy)
        o = self.env.execute(np.asarray(pol), None)
        return PersonAnswer("demonstration", pol, o.kind, tuple(o.value), self.seconds)


def test_the_persons_time_as_a_strategy_cost(world, tmp_path):
    """learner.person_time_cost = 0 (the default) leaves every choice as it was, whatever the response times;
    a large cost makes SGIM-ACTS ask a slow person less once its pairs are past their first episodes (measured:
    late share 3-3.5% against 11-33% without, seeds 7 and 8, 4,000 movements); the taught run still replays
    identically (the costs come from the recorded response times)."""

    def decisions(cost: float, seconds: float, movements: int) -> list:
        learner = dataclasses.replace(RunConfig().learner, person_time_cost=cost)
        cfg = RunConfig(algorithm="sgim-acts", movements=movements, person="beside", learner=learner)
        events: list = []
        sink = type("S", (), {"emit": lambda self, e: events.append(e), "close": lambda self: None})()
        run(cfg, 7, sink, world=with_person(world, cfg, PersonTeacher(Slow(world, seconds))))
        return [e for e in events if e.TOPIC == "decision"]

    def late_share(d: list) -> float:
        late = d[len(d) // 2 :]
        return sum(x.teacher == 4 for x in late) / len(late)

    assert decisions(0.0, 1.0, 400) == decisions(0.0, 120.0, 400)  # no cost: the response times change nothing
    free, priced = late_share(decisions(0.0, 120.0, 3000)), late_share(decisions(1000.0, 120.0, 3000))
    assert priced < free / 2, (priced, free)
    learner = dataclasses.replace(RunConfig().learner, person_time_cost=1000.0)
    cfg = RunConfig(algorithm="sgim-acts", movements=300, person="beside", learner=learner)
    summary = run_to_dir(cfg, 7, tmp_path, world=with_person(world, cfg, PersonTeacher(Slow(world, 120.0))))
    assert verify(summary.path).identical


def test_price_person_divides_the_persons_strategies_interest(world):
    from sgim_repro.experiment import price_person
    from sgim_repro.learner.core import MetaLevel
    from sgim_repro.learner.strategies import make_strategy

    learner = dataclasses.replace(RunConfig().learner, person_time_cost=0.5, strategy_cost=(("mimicry-4", 2.0),))
    taught = with_person(world, RunConfig(person="beside"), PersonTeacher(Scripted(world)))
    names = ("autonomous", "mimicry-1", "mimicry-4", "emulation-4")
    meta = MetaLevel(learner, world.env.spaces, names)
    price_person(meta, [make_strategy(n, 4) for n in names], taught, learner, [60.0, 120.0])
    assert meta.costs == [1.0, 1.0, 2.0 * 1.75, 1.75]  # a mean of 1.5 minutes: 1 + 0.5 x 1.5, times strategy_cost


def test_teach_command_errors_are_one_line(tmp_path):
    """A world the page cannot draw, a busy port, an existing run directory: one line, exit 2, nothing run."""
    import socket

    from typer.testing import CliRunner

    from sgim_repro.cli.app import app

    def teach(*args: str):
        base = ["teach", "--no-open", "--movements", "20", "--out", str(tmp_path / "runs"), "-q"]
        return CliRunner().invoke(app, [*base, *args])

    r = teach("--set", 'env="reach"')
    assert r.exit_code == 2 and "teach runs on the tabletop world" in r.output and len(r.output.splitlines()) == 1
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        r = teach("--port", str(busy.getsockname()[1]))
    assert r.exit_code == 2 and "cannot serve the teaching page on 127.0.0.1:" in r.output, r.output
    assert not (tmp_path / "runs").exists() or not any((tmp_path / "runs").iterdir())
    from sgim_repro.run_dirs import run_dir_name

    cfg = RunConfig(algorithm="sgim-acts", movements=20, person="beside")
    (tmp_path / "runs" / run_dir_name(cfg, 0)).mkdir(parents=True)
    r = teach()
    assert r.exit_code == 2 and "pass --force" in r.output


def test_figure_3_of_taught_runs(world, tmp_path):
    """A taught run draws like any other (`figure 3 --runs DIR -a ...`); the paper's nine missing from a folder of
    taught runs are to be taught, not run (`sgim-repro run` refuses a person's config)."""
    from typer.testing import CliRunner

    from sgim_repro.cli.app import app

    taught = with_person(world, CFG, PersonTeacher(Scripted(world)))
    run_to_dir(CFG, 0, tmp_path / "runs", world=taught)
    r = CliRunner().invoke(app, ["figure", "3", "--runs", str(tmp_path / "runs"), "--out", str(tmp_path / "f")])
    assert r.exit_code == 2 and "sgim-repro teach -a ALGORITHM" in r.output and "-a mimicry-4" in r.output
    args = ["figure", "3", "--runs", str(tmp_path / "runs"), "-a", "mimicry-4", "--out", str(tmp_path / "g")]
    r = CliRunner().invoke(app, args)
    assert r.exit_code == 0, r.output
    assert {line.split(",")[0] for line in (tmp_path / "g" / "fig3.csv").read_text().splitlines()[1:]} == {"mimicry-4"}


def test_verify_executes_the_persons_movements_again(world, tmp_path):
    """The replay does not copy the record's outcomes: it executes each preview and demonstration again, so a
    record whose demonstration outcome its policy does not reach (tampered, or another physics) is not identical,
    and the first difference is that answer."""
    import msgspec

    from sgim_repro.archive.writer import McapSink

    taught = with_person(world, CFG, PersonTeacher(Scripted(world)))
    summary = run_to_dir(CFG, 8, tmp_path / "runs", world=taught)
    events = read_archive(summary.path / "events.mcap").events()
    i = next(k for k, e in enumerate(events) if e.TOPIC == "teach_answer" and e.answer == "demonstration")
    moved = tuple(x + 0.01 for x in events[i].outcome)
    events[i] = msgspec.structs.replace(events[i], outcome=moved)
    forged = tmp_path / "forged"
    forged.mkdir()
    sink = McapSink(forged / "events.mcap")
    for e in events:
        sink.emit(e)
    sink.close()
    res = verify(forged)
    assert not res.identical
    assert res.first_difference["index"] == i and res.first_difference["topic"] == "teach_answer"
    assert tuple(res.first_difference["archived"]["outcome"]) == moved


def test_the_page_is_told_the_run_is_over_before_the_server_goes(world):
    clock = Clock()
    bridge = Bridge(world.env, clock=clock)
    assert bridge.told_page(timeout=0.1)  # no page was ever open: nothing to wait for
    bridge.state()  # a page polls at t = 0
    clock.t = 5.0
    bridge.finish("finished")
    assert not bridge.told_page(timeout=0.2)  # it has not polled since
    threading.Timer(0.1, bridge.state).start()
    assert bridge.told_page(timeout=5.0)
    assert bridge.state()["status"] == "finished"
