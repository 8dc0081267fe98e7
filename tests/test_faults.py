"""The fault-injection suite (docs/reliability.md, "The fault-injection suite").

Faults: archives truncated, flipped, appended to and replaced (at offsets drawn by hypothesis, and
every offset near the end); valid MCAP files that are not our record; manifests damaged the same ways;
``sgim-repro run`` killed with SIGINT, SIGTERM (and, under ``slow``, SIGKILL) at random moments; CLI
commands given bad paths. The contract, checked for every fault: a clear error naming the file, or a
prefix of the run flagged incomplete; never a traceback, never a hang (every wait is bounded), never a
silently wrong table, never a deleted or overwritten user file.

``python tests/test_faults.py`` runs this file and the ``fault``-marked tests of test_cache.py and
test_datasets.py (one fault per case), and prints how many faults were injected and how many met the
contract (``--slow`` adds the slow part).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import random
import re
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

# hypothesis keeps caches under ./.hypothesis unless told otherwise: not in the work tree (no example database
# is written either, see FAST)
os.environ.setdefault("HYPOTHESIS_STORAGE_DIRECTORY", str(Path(tempfile.gettempdir()) / "sgim-repro-hypothesis"))

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from mcap.writer import CompressionType, Writer
from typer.testing import CliRunner

from sgim_repro.archive.reader import MAGIC, Archive, ArchiveError, read_archive, read_archive_bytes
from sgim_repro.archive.tables import tables
from sgim_repro.archive.verify import read_manifest, verify
from sgim_repro.archive.writer import McapSink
from sgim_repro.cli.app import app
from sgim_repro.config import canonical_json
from sgim_repro.events import EVENT_TYPES, Movement, json_schema
from sgim_repro.experiment import RunConfig, run
from sgim_repro.run_dirs import run_dir_name, run_to_dir
from sgim_repro.sinks import MemorySink, Tee

runner = CliRunner()
FLUSH = 50  # movements per flushed chunk of the recorded archive
CFG = RunConfig(algorithm="sgim-acts", movements=300, eval_every=100)
FAST = settings(deadline=None, database=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
# -P: never put the working folder first on sys.path (from a checkout it would shadow the installed package,
# whose cli/, viewers/... are mapped under sgim_repro.)
CLI = [sys.executable, "-P", "-c", "from sgim_repro.cli.app import main; main()"]


# ----- the tally printed by `python tests/test_faults.py` -----------------------------------------------------
@contextlib.contextmanager
def fault(kind: str):
    """One injected fault: counted as injected, and as meeting the contract if the block passes."""
    log = os.environ.get("SGIM_FAULTS_LOG")
    if log:
        with open(log, "a") as f:
            f.write(json.dumps({"kind": kind, "event": "injected"}) + "\n")
    yield
    if log:
        with open(log, "a") as f:
            f.write(json.dumps({"kind": kind, "event": "met"}) + "\n")


# ----- fixtures ------------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def recorded(world, tmp_path_factory):
    """An archive of 300 movements in chunks of 50 (bytes, path) and the run's events in memory."""
    d = tmp_path_factory.mktemp("faults")
    mem = MemorySink()
    sink = McapSink(d / "events.mcap", flush_every=FLUSH)
    run(CFG, 4, Tee(sink, mem), world=world)
    sink.close()
    return (d / "events.mcap").read_bytes(), mem.events


@pytest.fixture(scope="module")
def run_dir(world, tmp_path_factory):
    """A run directory made by the runner (archive and manifest)."""
    out = tmp_path_factory.mktemp("rundir")
    return run_to_dir(RunConfig(algorithm="sagg-riac", movements=120, eval_every=60), 0, out, world=world).path


def prefix_contract(arc: Archive, events: list, where: Path) -> None:
    """A read that did not raise: flagged (unless whole), naming the file, a prefix of whole chunks, and its
    tables say exactly that prefix."""
    got = arc.events()
    assert got == events[: len(got)], "not a prefix of the run"
    if arc.complete:
        assert got == events
    else:
        assert arc.problem and str(where) in arc.problem and "incomplete" in arc.problem
        moves = sum(isinstance(e, Movement) for e in got)
        assert moves % FLUSH == 0 or moves == CFG.movements, "not whole flushed chunks"
    t = tables([arc])
    assert t["runs"]["complete"].to_list() == [arc.complete]
    assert t["movements"]["index"].to_list() == [e.index for e in got if isinstance(e, Movement)]


def error_contract(exc: ArchiveError, where: Path) -> None:
    msg = str(exc)
    assert str(where) in msg and "\n" not in msg
    assert re.search(r"corrupt|not an MCAP archive|not an sgim-repro archive|does not match|not JSON", msg), msg


def read_contract(blob: bytes, events: list, kind: str, where: Path = Path("/faults/events.mcap")) -> Archive | None:
    with fault(kind):
        try:
            arc = read_archive_bytes(blob, where)
        except ArchiveError as exc:
            error_contract(exc, where)
            return None
        try:
            prefix_contract(arc, events, where)
        except ArchiveError as exc:  # a message that does not decode: also a clear error
            error_contract(exc, where)
        return arc


# ----- archives: truncated, flipped, appended to, replaced ------------------------------------------------------
@FAST
@given(data=st.data())
def test_truncated_anywhere_is_a_flagged_prefix(recorded, data):
    blob, events = recorded
    cut = data.draw(st.integers(0, len(blob) - 1), label="cut")
    arc = read_contract(blob[:cut], events, "archive: truncated")
    assert arc is not None and not arc.complete  # a cut file is never an error: it is a prefix


@pytest.mark.parametrize("short", range(1, 41))
def test_cut_near_the_end_keeps_the_whole_run_flagged(recorded, short):
    blob, events = recorded
    arc = read_contract(blob[:-short], events, "archive: truncated")
    assert arc is not None and not arc.complete and len(arc.events()) == len(events)


def flips(recorded, data):
    blob, events = recorded
    b = bytearray(blob)
    at_mask = st.tuples(st.integers(0, len(b) - 1), st.integers(1, 255))
    for at, mask in data.draw(st.lists(at_mask, min_size=1, max_size=3, unique_by=lambda f: f[0]), label="flips"):
        b[at] ^= mask
    arc = read_contract(bytes(b), events, "archive: flipped")
    assert arc is None or not arc.complete


@FAST
@given(data=st.data())
def test_flipped_bytes_are_an_error_or_a_flagged_prefix(recorded, data):
    flips(recorded, data)


@FAST
@given(extra=st.binary(min_size=1, max_size=300))
def test_bytes_after_the_footer_are_flagged(recorded, extra):
    blob, events = recorded
    arc = read_contract(blob + extra, events, "archive: appended")
    assert arc is not None and not arc.complete and len(arc.events()) == len(events)
    assert f"{len(extra)} unexpected byte(s)" in arc.problem


def cut_and_append(recorded, data):
    blob, events = recorded
    cut = data.draw(st.integers(0, len(blob) - 1), label="cut")
    arc = read_contract(blob[:cut] + data.draw(st.binary(min_size=1, max_size=64)), events, "archive: cut+appended")
    assert arc is None or not arc.complete


@FAST
@given(data=st.data())
def test_appended_to_a_cut_file(recorded, data):
    cut_and_append(recorded, data)


@FAST
@given(junk=st.one_of(st.binary(max_size=400), st.binary(max_size=400).map(lambda b: MAGIC + b)))
def test_replaced_by_junk(recorded, junk):
    _, events = recorded
    arc = read_contract(junk, events, "archive: replaced")
    assert arc is None or (not arc.complete and arc.n_events == 0)


# ----- valid MCAP files that are not our record ------------------------------------------------------------------
def write_foreign(path: Path, src: Archive, **how) -> None:
    """Rewrite ``src``'s messages with another tool's choices (a profile, encodings, schemas, topics, fields)."""
    with open(path, "wb") as f:
        w = Writer(f, compression=CompressionType.ZSTD)
        w.start(profile=how.get("profile", "sgim-repro"), library="another tool 1.0")
        ch = {}
        for cls in EVENT_TYPES:
            s = json_schema(cls)
            if how.get("schema_fields"):
                s["properties"] = {"x": {"type": "number"}}
            sid = w.register_schema(
                how.get("schema_name", s["title"]), how.get("schema_encoding", "jsonschema"), canonical_json(s).encode()
            )
            topic = how.get("topics", {}).get(cls.TOPIC, cls.TOPIC)
            ch[cls.TOPIC] = w.register_channel(topic, how.get("encoding", "json"), sid)
        for seq, (_, topic, i) in enumerate(src._order):
            data = src.raw[topic][i]
            if "mutate" in how:
                data = how["mutate"](topic, data)
            w.add_message(ch[topic], log_time=seq, publish_time=seq, data=data, sequence=seq)
        w.finish()


def _edit(field, value=None, drop=False):
    def mutate(topic, data):
        d = json.loads(data)
        if field in d:
            if drop:
                del d[field]
            else:
                d[field] = value
        return canonical_json(d).encode()

    return mutate


FOREIGN = {
    "profile": {"profile": "ros2"},
    "message encoding": {"encoding": "cdr"},
    "schema encoding": {"schema_encoding": "protobuf"},
    "unknown schema": {"schema_name": "other.Thing"},
    "schema fields": {"schema_fields": True},
    "topic": {"topics": {"movement": "/arm/movement"}},
    "missing field": {"mutate": _edit("policy", drop=True)},
    "missing string": {"mutate": _edit("kind", drop=True)},
    "scalar for vector": {"mutate": _edit("policy", 3.0)},
    "nested vector": {"mutate": _edit("policy", [[1.0]])},
    "number for string": {"mutate": _edit("kind", 5)},
    "string for integer": {"mutate": _edit("index", "7")},
    "null in vector": {"mutate": _edit("value", [None, 1.0])},
    "list for object": {"mutate": _edit("errors", [1, 2])},
    "extra field": {"mutate": lambda t, d: d[:-1] + b',"zzz":1}'},
    "not JSON": {"mutate": lambda t, d: b"\x00\x01" + d},
    "pretty JSON": {"mutate": lambda t, d: json.dumps(json.loads(d), indent=1).encode()},
    "array message": {"mutate": lambda t, d: b"[1, 2]"},
    "huge budget": {
        "mutate": lambda t, d: (
            canonical_json({**json.loads(d), "config": {**json.loads(d)["config"], "movements": 10**23}}).encode()
            if t == "run_started"
            else d
        )
    },
}


@pytest.mark.parametrize("case", FOREIGN)
def test_a_foreign_record_is_one_clear_error_everywhere(recorded, tmp_path, case):
    src = read_archive_bytes(recorded[0], Path("src.mcap"))
    d = tmp_path / "sgim-acts-s4"
    d.mkdir()
    f = d / "events.mcap"
    write_foreign(f, src, **FOREIGN[case])
    with fault("archive: not our record"):
        errors = []
        try:
            arc = read_archive(f)
        except ArchiveError as exc:
            errors.append(str(exc))
        else:
            for step in (arc.check, lambda: tables([arc])):
                try:
                    step()
                    errors.append(None)
                except ArchiveError as exc:
                    errors.append(str(exc))
        # a valid record with an invalid config: an error where the config is read; pretty JSON: the events are
        # valid JSON of the schema, whose layout does not matter
        if case in ("huge budget", "pretty JSON"):
            assert errors == [None, None]
        else:
            assert all(e and str(f) in e and "\n" not in e for e in errors), errors
        for cmd in (["inspect", str(d)], ["verify", "-q", str(d)]):
            res = runner.invoke(app, cmd)
            if case == "pretty JSON" and cmd[0] == "verify":  # the same events, other bytes: DIFFERENT, exit 1
                assert res.exit_code == 1 and "DIFFERENT" in res.output
                continue
            if case == "pretty JSON" and cmd[0] == "inspect":
                assert res.exit_code == 0
                continue
            assert res.exit_code == 2 and str(f) in res.output and "Traceback" not in res.output, (cmd, res.output)
            assert len(res.output.strip().splitlines()) == 1, res.output


def test_figure_names_a_foreign_archive(world, tmp_path):
    """`figure` builds tables: a foreign record among the runs is one line naming its file, not a traceback."""
    from sgim_repro.experiment import ALGORITHMS

    runs = tmp_path / "runs"
    for alg in ALGORITHMS:
        run_to_dir(RunConfig(algorithm=alg, movements=40, eval_every=20), 0, runs, world=world)
    bad = runs / run_dir_name(RunConfig(movements=40, eval_every=20), 0) / "events.mcap"
    src = read_archive(bad)
    bad.unlink()
    write_foreign(bad, src, mutate=_edit("kind", 5))
    before = snapshot(tmp_path)
    with fault("archive: not our record (figure)"):
        res = runner.invoke(app, ["figure", "3", "--runs", str(runs), "--out", str(tmp_path / "fig"), "-q"])
        assert res.exit_code == 2 and str(bad) in res.output and "Traceback" not in res.output, res.output
        assert len(res.output.strip().splitlines()) == 1
        assert_kept(before, tmp_path)


# ----- manifests ---------------------------------------------------------------------------------------------------
@FAST
@given(data=st.data())
def test_a_damaged_manifest_is_read_or_named(run_dir, data, tmp_path_factory):
    good = (run_dir / "manifest.json").read_bytes()
    how = data.draw(st.sampled_from(["cut", "flip", "replace"]), label="how")
    if how == "cut":
        bad = good[: data.draw(st.integers(0, len(good) - 1))]
    elif how == "flip":
        b = bytearray(good)
        b[data.draw(st.integers(0, len(b) - 1))] ^= data.draw(st.integers(1, 255))
        bad = bytes(b)
    else:
        bad = data.draw(st.one_of(st.binary(max_size=200), st.text(max_size=200).map(str.encode)))
    d = tmp_path_factory.mktemp("man")
    (d / "manifest.json").write_bytes(bad)
    with fault(f"manifest: {how}"):
        try:
            m = read_manifest(d / "events.mcap")
        except ArchiveError as exc:
            assert str(d / "manifest.json") in str(exc) and "\n" not in str(exc)
        else:
            assert isinstance(m, dict)
            assert all(m.get(k) is None or isinstance(m[k], dict) for k in ("platform", "git"))


@pytest.mark.parametrize(
    "content", [b"", b'{"platform": ', b"[1, 2]", b"\xff\xfe", b'{"platform": 3}', b'{"git": "x"}', "folder"]
)
def test_verify_names_a_damaged_manifest_before_rerunning(run_dir, tmp_path, content):
    d = tmp_path / run_dir.name
    d.mkdir()
    (d / "events.mcap").write_bytes((run_dir / "events.mcap").read_bytes())
    if content == "folder":
        (d / "manifest.json").mkdir()
    else:
        (d / "manifest.json").write_bytes(content)
    before = snapshot(tmp_path)
    with fault("manifest: verify"):
        res = runner.invoke(app, ["verify", "-q", str(d)])
        assert res.exit_code == 2 and str(d / "manifest.json") in res.output and "Traceback" not in res.output
        assert len(res.output.strip().splitlines()) == 1, res.output
        assert_kept(before, tmp_path)
    with fault("manifest: inspect"):  # the archive is still inspected; the manifest's problem is one line of it
        res = runner.invoke(app, ["inspect", str(d)])
        assert res.exit_code == 0 and "Traceback" not in res.output
        assert any(
            line.startswith("manifest ") and str(d / "manifest.json") in line for line in res.output.splitlines()
        )
        assert_kept(before, tmp_path)


# ----- CLI commands with bad paths -------------------------------------------------------------------------------
def snapshot(root: Path) -> dict[str, str | None]:
    """Every file (sha256) and folder (None) under ``root``."""
    out: dict[str, str | None] = {}
    for p in sorted(root.rglob("*")):
        out[str(p)] = None if p.is_dir() else hashlib.sha256(p.read_bytes()).hexdigest()
    return out


def assert_kept(before: dict[str, str | None], root: Path) -> None:
    """Nothing that existed was deleted or changed."""
    after = snapshot(root)
    lost = [p for p, h in before.items() if p not in after or after[p] != h]
    assert not lost, f"deleted or changed: {lost}"


@pytest.fixture
def mess(tmp_path, run_dir):
    """A folder with the usual mistakes: a folder, a file, a non-UTF-8 file, bad TOML, a run with a damaged
    manifest."""
    (tmp_path / "adir").mkdir()
    (tmp_path / "afile").write_text("my notes\n")
    (tmp_path / "latin1.toml").write_bytes("movements = 5 # café\n".encode("latin-1"))
    (tmp_path / "bad.toml").write_text("movements = [\n")
    (tmp_path / "badman").mkdir()
    (tmp_path / "badman" / "events.mcap").write_bytes((run_dir / "events.mcap").read_bytes())
    (tmp_path / "badman" / "manifest.json").write_text('{"platform": ')
    (tmp_path / "cut.mcap").write_bytes(b"\x89MCAP0\r")
    return tmp_path


BAD_PATHS = [
    (["run", "--config", "{d}/adir", "--out", "{d}/o"], "{d}/adir", "folder"),
    (["run", "--config", "{d}/latin1.toml", "--out", "{d}/o"], "{d}/latin1.toml", "UTF-8"),
    (["run", "--config", "{d}/bad.toml", "--out", "{d}/o"], "{d}/bad.toml", "TOML"),
    (["run", "--config", "{d}/missing.toml", "--out", "{d}/o"], "{d}/missing.toml", "does not exist"),
    (["run", "--out", "{d}/afile", "--movements", "5"], "{d}/afile", "not a folder"),
    (["run", "--out", "{d}/afile/sub", "--movements", "5"], "{d}/afile/sub", "cannot create"),
    (["config", "show", "--config", "{d}/adir"], "{d}/adir", "folder"),
    (["config", "show", "--config", "{d}/latin1.toml"], "{d}/latin1.toml", "UTF-8"),
    (["inspect", "{d}/adir"], "{d}/adir/events.mcap", "no such archive"),
    (["inspect", "{d}/afile"], "{d}/afile", "not an MCAP archive"),
    (["inspect", "{d}/missing"], "{d}/missing", "no such archive"),
    (["verify", "-q", "{d}/afile"], "{d}/afile", "not an MCAP archive"),
    (["verify", "-q", "{d}/badman"], "{d}/badman/manifest.json", "not valid JSON"),
    (["verify", "-q", "{d}/cut.mcap"], "{d}/cut.mcap", "no run_started"),
    (["view", "{d}/badman", "--save", "{d}/adir"], "{d}/adir", "folder"),
    (["view", "{d}/badman", "--save", "{d}/afile/x.rrd"], "{d}/afile", "not a folder"),
    (["view", "{d}/badman", "--save", "{d}/nodir/x.rrd"], "{d}/nodir", "does not exist"),
    (["view", "{d}/afile", "--save", "{d}/x.rrd"], "{d}/afile", "not an MCAP archive"),
    (["figure", "3", "--runs", "{d}/afile", "--out", "{d}/f", "-q"], "{d}/afile", "not a folder of runs"),
    (["claims", "--runs", "{d}/afile", "-q"], "{d}/afile", "not a folder of runs"),
    (["env", "show", "--out", "{d}/afile/sub", "--samples", "1"], "{d}/afile/sub", ""),
    (["sweep", "status", "{d}/adir"], "{d}/adir", ""),
    (["run", "--movements", str(10**23), "--out", "{d}/o"], "RunConfig.movements", "maximum"),
    (["run", "--set", "movements=20000000", "--out", "{d}/o"], "RunConfig.movements", "maximum"),
]


@pytest.mark.parametrize(
    ("args", "named", "says"), BAD_PATHS, ids=[f"{i}-{a[0]}" for i, (a, _, _) in enumerate(BAD_PATHS)]
)
def test_a_bad_path_is_one_line_naming_it(mess, args, named, says):
    before = snapshot(mess)
    with fault("cli: bad path"):
        res = runner.invoke(app, [a.format(d=mess) for a in args])
        assert res.exception is None or isinstance(res.exception, SystemExit), res.exception
        assert res.exit_code == 2, res.output
        lines = res.output.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("error: "), res.output
        assert named.format(d=mess) in lines[0] and says in lines[0], lines[0]
        assert "Traceback" not in res.output
        assert_kept(before, mess)
        assert not (mess / "o").exists() or not any((mess / "o").iterdir())  # no run was started


def test_debug_shows_the_trace_and_a_bug_is_not_a_user_error(monkeypatch, tmp_path):
    import errno

    import sgim_repro.archive.verify as v

    def unreadable(*a, **k):
        raise OSError(errno.EACCES, "Permission denied", str(tmp_path / "x.mcap"))

    monkeypatch.setattr(v, "verify", unreadable)
    res = runner.invoke(app, ["verify", str(tmp_path)])
    assert res.exit_code == 2 and res.output.strip() == f"error: {tmp_path / 'x.mcap'}: Permission denied"
    res = runner.invoke(app, ["--debug", "verify", str(tmp_path)])
    assert isinstance(res.exception, PermissionError)  # re-raised, with its traceback
    monkeypatch.setattr(v, "verify", lambda *a, **k: {}["a bug"])
    res = runner.invoke(app, ["verify", str(tmp_path)])
    assert res.exit_code == 70 and "unexpected KeyError" in res.output and "--debug" in res.output


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_any_command_interrupted_says_so(monkeypatch, tmp_path, sig):
    import sgim_repro.archive.verify as v

    def killed(*a, **k):
        os.kill(os.getpid(), sig)
        time.sleep(5)  # the handler raises before this ends
        raise AssertionError("the signal was not handled")

    monkeypatch.setattr(v, "verify", killed)
    old = signal.getsignal(sig)
    with fault(f"signal: {signal.Signals(sig).name} (other command)"):
        res = runner.invoke(app, ["verify", str(tmp_path)])
        assert res.exit_code == 128 + sig and res.output.strip() == f"error: interrupted by {signal.Signals(sig).name}"
        assert signal.getsignal(sig) is old  # the handler is the command's only


# ----- runs killed midway ---------------------------------------------------------------------------------------
def start_run(out: Path, movements: int = 200_000) -> subprocess.Popen:
    return subprocess.Popen(
        [*CLI, "run", "--movements", str(movements), "--out", str(out), "-q"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )


def wait_for(cond, proc: subprocess.Popen, timeout: float = 90.0) -> None:
    deadline = time.monotonic() + timeout
    while not cond():
        if proc.poll() is not None:
            raise AssertionError(f"the run ended early: {proc.returncode} {proc.communicate()}")
        if time.monotonic() > deadline:
            proc.kill()
            proc.communicate(timeout=30)
            raise AssertionError("the run never got going")
        time.sleep(0.05)


def finish(proc: subprocess.Popen, timeout: float = 60.0) -> tuple[int, str, str]:
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.communicate(timeout=30)
        raise AssertionError("the run did not stop after the signal") from None
    return proc.returncode, out, err


def kill_contract(tmp_path: Path, sig: int, delay: float = 0.0, twice: bool = False, check_prefix: bool = False):
    name = signal.Signals(sig).name
    d = tmp_path / run_dir_name(RunConfig(movements=200_000), 0)
    proc = start_run(tmp_path)
    with fault(f"signal: {name} (run)"):
        if delay:  # a random moment once the run has started (its manifest written)
            wait_for(lambda: (d / "manifest.json").exists(), proc)
            time.sleep(delay)
        else:  # once a chunk is on disk
            wait_for(lambda: (d / "events.mcap").exists() and (d / "events.mcap").stat().st_size > 50_000, proc)
        proc.send_signal(sig)
        if twice:
            proc.send_signal(sig)
        rc, out, err = finish(proc)
        assert "Traceback" not in err + out, err
        arc = read_archive(d / "events.mcap")
        manifest = json.loads((d / "manifest.json").read_text())
        assert not arc.complete and manifest["complete"] is False
        moves = arc.raw.get("movement", [])
        assert [json.loads(m)["index"] for m in moves] == list(range(len(moves)))
        if sig == signal.SIGKILL:
            assert rc == -signal.SIGKILL and "the file was cut" in arc.problem
            assert len(moves) % 1000 == 0  # whole flushed chunks (flush_every = 1000)
            return arc
        assert rc == 128 + sig, (rc, err)
        lines = err.strip().splitlines()
        assert len(lines) == 1, err
        m = re.fullmatch(
            rf"error: interrupted by {name} at movement (\d+) of 200000: (.+) is an incomplete prefix.*", lines[0]
        )
        assert m and Path(m[2]) == d / "events.mcap", lines[0]
        assert manifest["interrupted"]["signal"] == name
        if not twice:  # nothing lost: the archive has every movement up to the signal
            assert len(moves) == int(m[1]) == int(manifest["interrupted"]["movements"])
            assert f"interrupted by {name} at movement {m[1]}" in arc.problem
        if check_prefix:  # the prefix is the run's own: a re-run matches it event for event
            res = verify(d)
            assert res.first_difference["rerun"] == f"the same {arc.n_events}, then more", res.first_difference
        return arc


def test_sigterm_keeps_every_movement_and_says_so(tmp_path):
    kill_contract(tmp_path, signal.SIGTERM, check_prefix=True)


def test_sigint_keeps_every_movement_and_says_so(tmp_path):
    kill_contract(tmp_path, signal.SIGINT)


@pytest.mark.slow
@pytest.mark.parametrize("i", range(8))
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_killed_at_a_random_moment(tmp_path, sig, i):
    kill_contract(tmp_path, sig, delay=random.Random(i * 31 + sig).uniform(0.0, 2.5), check_prefix=i % 4 == 0)


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signalled_twice(tmp_path, sig):
    kill_contract(tmp_path, sig, twice=True)


@pytest.mark.slow
def test_sigkill_leaves_the_flushed_chunks(tmp_path):
    kill_contract(tmp_path, signal.SIGKILL)


# ----- the slow part: every offset near the ends, many more draws -----------------------------------------------
@pytest.mark.slow
def test_every_cut_and_flip_near_the_ends(recorded):
    blob, events = recorded
    n = len(blob)
    offsets = sorted(set(range(0, 400)) | set(range(n - 1500, n)) | set(range(400, n - 1500, 97)))
    for k in offsets:
        arc = read_contract(blob[:k], events, "archive: truncated")
        assert arc is not None and not arc.complete
        for mask in (0x01, 0x80):
            b = bytearray(blob)
            b[k] ^= mask
            arc = read_contract(bytes(b), events, "archive: flipped")
            assert arc is None or not arc.complete


MANY = settings(FAST, max_examples=2000)


@pytest.mark.slow
@MANY
@given(data=st.data())
def test_many_flips(recorded, data):
    flips(recorded, data)


@pytest.mark.slow
@MANY
@given(data=st.data())
def test_many_cuts_and_appends(recorded, data):
    cut_and_append(recorded, data)


#: The other suites whose ``fault``-marked tests inject faults (one per case): the run cache, the datasets.
ALSO = ("test_cache.py", "test_datasets.py", "test_trust.py", "test_world_faults.py")

if __name__ == "__main__":  # the tally: python tests/test_faults.py [--slow]
    from collections import Counter

    fd, log = tempfile.mkstemp(prefix="sgim-faults-", suffix=".jsonl")
    os.close(fd)
    t0 = time.perf_counter()
    select = [] if "--slow" in sys.argv else ["-m", "not slow"]
    code = subprocess.run(
        [
            sys.executable,
            "-P",
            "-m",
            "pytest",
            __file__,
            *(str(Path(__file__).with_name(f)) for f in ALSO),
            "-q",
            "-p",
            "no:cacheprovider",
            *select,
        ],
        env={**os.environ, "SGIM_FAULTS_LOG": log},
    ).returncode
    counts: Counter[tuple[str, str]] = Counter()
    for line in Path(log).read_text().splitlines():
        r = json.loads(line)
        counts[r["kind"], r["event"]] += 1
    os.unlink(log)
    print(f"\n{'fault':44s} {'injected':>9s} {'met':>9s}")
    for k in sorted({k for k, _ in counts}):
        print(f"{k:44s} {counts[k, 'injected']:9d} {counts[k, 'met']:9d}")
    injected = sum(v for (_, e), v in counts.items() if e == "injected")
    met = sum(v for (_, e), v in counts.items() if e == "met")
    ok = met == injected and code == 0
    verdict = "all of them met the contract" if ok else f"{injected - met} did not (pytest exit {code})"
    print(f"{injected} faults injected, {met} met the contract: {verdict} ({time.perf_counter() - t0:.0f} s)")
    sys.exit(0 if ok else 1)
