import hashlib
import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import msgspec
import polars as pl
import pytest
from mcap.reader import make_reader

from sgim_repro.archive.columnar import COPY_TABLES, to_parquet
from sgim_repro.archive.reader import ArchiveError, read_archive
from sgim_repro.archive.tables import TABLE_NAMES, schemas, tables
from sgim_repro.archive.verify import verify
from sgim_repro.archive.writer import McapSink
from sgim_repro.events import (
    CORE_TYPES,
    EVENT_TYPES,
    RENAMED,
    SCHEMA_VERSION,
    Evaluation,
    Movement,
    RunFinished,
    json_schema,
    pack_vector,
    unpack_vector,
    vector_fields,
)
from sgim_repro.experiment import RunConfig, run
from sgim_repro.run_dirs import RunExistsError, run_dir_name, run_to_dir
from sgim_repro.sinks import MemorySink, Tee

CFG = RunConfig(movements=2500, eval_every=250)


@pytest.fixture(scope="module")
def recorded(world, tmp_path_factory):
    """One run recorded to MCAP (flushed every 500 movements) together with its in-memory events."""
    d = tmp_path_factory.mktemp("arc")
    mem = MemorySink()
    sink = McapSink(d / "a.mcap", flush_every=500)
    run(CFG, 5, Tee(sink, mem), world=world)
    sink.close()
    return d / "a.mcap", mem.events


def test_round_trip_events(recorded):
    path, events = recorded
    arc = read_archive(path)
    assert arc.complete and arc.problem is None
    assert arc.events() == events
    assert arc.metadata["run"]["seed"] == "5"
    assert json.loads(arc.metadata["config"]["json"])["movements"] == 2500


def test_same_seed_same_bytes_and_a_different_seed_differs(world, recorded, tmp_path):
    path, _ = recorded
    again = tmp_path / "b.mcap"
    sink = McapSink(again, flush_every=500)
    run(CFG, 5, sink, world=world)
    sink.close()
    assert hashlib.sha256(again.read_bytes()).digest() == hashlib.sha256(path.read_bytes()).digest()
    other = tmp_path / "c.mcap"
    sink = McapSink(other, flush_every=500)
    run(CFG, 6, sink, world=world)
    sink.close()
    assert other.read_bytes() != path.read_bytes()


def test_reference_reader_with_crc_validation(recorded):
    path, events = recorded
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        summary = reader.get_summary()
        topics = {c.topic for c in summary.channels.values()}
        assert topics == {t.TOPIC for t in CORE_TYPES}  # the on-demand ones (a person teacher's) only when used
        assert {s.encoding for s in summary.schemas.values()} == {"jsonschema"}
        msgs = list(reader.iter_messages(log_time_order=False))
    assert len(msgs) == len(events)
    moves = [(m.log_time, json.loads(m.data)["index"]) for _, c, m in msgs if c.topic == "movement"]
    assert all(t == i * 1_000_000 for t, i in moves)  # logical clock: a movement's own index, 1 ms each
    times = [m.log_time for _, _, m in msgs]
    assert times == sorted(times)
    assert all(m.publish_time == m.log_time for _, _, m in msgs)


def test_the_clock_is_stated_in_the_archive_and_reads_as_milliseconds(recorded):
    """Schema 2 on: MCAP tools see a run of N movements last N ms from time 0, stated in the ``run`` metadata."""
    path, events = recorded
    with open(path, "rb") as f:
        reader = make_reader(f)
        stats = reader.get_summary().statistics
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
    n = sum(isinstance(e, Movement) for e in events)
    assert stats.message_start_time == 0
    assert stats.message_end_time == n * 1_000_000  # the final evaluation, after the last movement
    assert meta["run"]["schema_version"] == str(SCHEMA_VERSION) == "4"
    assert "1 ms" in meta["run"]["clock"]
    assert "byte planes" in meta["run"]["vectors"]
    assert read_archive(path).started().schema_version == 4


def test_a_version_1_archive_is_rewritten_byte_for_byte_and_read_like_version_2(recorded, tmp_path):
    """``McapSink(schema_version=1)`` writes what sgim-repro wrote before version 2 (bare movement index as
    ``log_time``, no clock metadata, v1 schema ids); it reads back to the same events but the start event's
    ``schema_version``."""
    _, events = recorded
    v1 = tmp_path / "v1.mcap"
    sink = McapSink(v1, flush_every=500, schema_version=1)
    for e in events:
        sink.emit(e)
    sink.close()
    with open(v1, "rb") as f:
        reader = make_reader(f)
        msgs = list(reader.iter_messages(log_time_order=False))
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        ids = {json.loads(s.data)["$id"] for s in reader.get_summary().schemas.values()}
    clock = [m.log_time for _, c, m in msgs if c.topic == "movement"]
    assert clock == list(range(len(clock)))
    assert set(meta["run"]) == {"algorithm", "seed", "config_hash"}
    assert all(i.endswith("/v1") for i in ids)
    back = read_archive(v1).events()
    assert back[0].schema_version == 1
    assert back[1:] == events[1:]
    with pytest.raises(ValueError, match="schema_version = 5: expected one of 1, 2, 3, 4"):
        McapSink(tmp_path / "v5.mcap", schema_version=5)
    assert not (tmp_path / "v5.mcap").exists()


def test_packed_vectors_are_exact_and_hand_computed():
    """Schema 3's float vectors: base64 of the float64 little-endian bytes in byte planes."""
    # 1.0 = 00 00 00 00 00 00 f0 3f, -2.0 = 00 00 00 00 00 00 00 c0: planes 0-5 are zeros, plane 6 is f0 00,
    # plane 7 is 3f c0; base64 of twelve zero bytes then f0 00 3f c0
    assert pack_vector((1.0, -2.0)) == "AAAAAAAAAAAAAAAA8AA/wA=="
    assert pack_vector((1.0,)) == "AAAAAAAA8D8=" and pack_vector(()) == ""
    for v in [(-0.0, 5e-324, 1.7976931348623157e308, 0.1), (0.3,) * 7, ()]:
        back = unpack_vector(pack_vector(v))
        assert back == list(v) and [math.copysign(1, x) for x in back] == [math.copysign(1, x) for x in v]
    for bad, why in [
        ("AAAAAAAA8D8", "not base64"),
        ("AAAA", "not a whole number"),
        ("!!!!", "not base64"),
        ("AAAAAAAA8D9=", "not canonical base64"),  # padding bits not zero: polars' decoder refuses it too
    ]:
        with pytest.raises(ValueError, match=why):
            unpack_vector(bad)
    with pytest.raises(ValueError, match="not finite"):
        unpack_vector(pack_vector((1.0,))[:-4] + "+H8=")  # 7ff0...: infinity
    with pytest.raises(ValueError, match="non-finite"):
        pack_vector((1.0, float("nan")))


def _written(events, path, version):
    path.parent.mkdir(parents=True, exist_ok=True)
    sink = McapSink(path, flush_every=500, schema_version=version)
    for e in events:
        sink.emit(e)
    sink.close()
    return path


def test_a_version_3_archive_packs_its_vectors_and_reads_like_version_2(recorded, tmp_path):
    """The same events in versions 2 and 3: version 3's vectors are strings, every other field the same; both
    read back to the same events (but the start event's version) and the same tables, also read together."""
    _, events = recorded
    v3 = _written(events, tmp_path / "v3" / "events.mcap", 3)
    v2 = _written(events, tmp_path / "v2" / "events.mcap", 2)
    a3, a2 = read_archive(v3), read_archive(v2)
    assert {t for t, f in a3.forms.items() if f == 3} == {"decision", "demonstration", "movement", "episode", "split"}
    assert set(a2.forms.values()) == {2}
    m3, m2 = json.loads(a3.raw["movement"][4]), json.loads(a2.raw["movement"][4])
    assert m3["policy"] == pack_vector(tuple(m2["policy"])) and type(m2["policy"]) is list
    assert {k: v for k, v in m3.items() if k not in ("policy", "value")} == {
        k: v for k, v in m2.items() if k not in ("policy", "value")
    }
    assert a3.decode("movement", 4) == a2.decode("movement", 4)
    assert a2.events()[1:] == a3.events()[1:] == events[1:]
    assert (a2.started().schema_version, a3.started().schema_version) == (2, 3)
    t3, t2, both = tables([v3]), tables([a2]), tables([a2, v3])
    for name in TABLE_NAMES:
        assert t3[name].equals(t2[name]), name
        # one call, two encodings; the run names carry the config hash (a clash)
        assert both[name].drop("run").equals(pl.concat([t2[name], t3[name]]).drop("run")), name
    assert v3.stat().st_size < 0.9 * v2.stat().st_size


def test_version_4_renames_movement_and_stores_a_columnar_copy(recorded, tmp_path):
    """Version 4: the field ``movement`` has one name per meaning (events.RENAMED), every other field as in
    version 3; the archive holds each event table as a Parquet attachment, which gives the same tables as the
    messages and is checked against them (Archive.check)."""
    path, events = recorded
    v3 = _written(events, tmp_path / "v3" / "events.mcap", 3)
    a4, a3 = read_archive(path), read_archive(v3)
    assert set(RENAMED) <= {t for t, f in a4.forms.items() if f == 4} and not a3.attachments
    assert sorted(a4.attachments) == sorted(f"tables/{n}.parquet" for n in COPY_TABLES)
    d4, d3 = json.loads(a4.raw["decision"][0]), json.loads(a3.raw["decision"][0])
    assert d4.pop("movements_before") == d3.pop("movement") and d4 == d3
    e4, e3 = json.loads(a4.raw["episode"][0]), json.loads(a3.raw["episode"][0])
    assert e4.pop("movements_after") == e3.pop("movement") and e4 == e3
    assert a4.events()[1:] == a3.events()[1:] == events[1:]
    a4.check()
    t4, t3 = tables([path]), tables([v3])
    for name in TABLE_NAMES:
        assert t4[name].equals(t3[name]), name
    assert t4["decisions"]["movements_before"].to_list()[:2] == [0, t4["episodes"]["movements"][0]]
    assert (t4["episodes"]["movements_after"] == t4["episodes"]["movements"].cum_sum()).all()
    with open(path, "rb") as f:  # MCAP tools see the copy
        names = [a.name for a in make_reader(f).iter_attachments()]
    assert names == [f"tables/{n}.parquet" for n in COPY_TABLES]


def test_a_columnar_copy_that_differs_from_the_messages_is_caught(recorded):
    """A copy with a changed row fails Archive.check (verify's) naming the table; one with other columns, or
    another number of rows, fails the tables too."""
    from sgim_repro.archive.columnar import frame

    path, events = recorded
    moves = [e for e in events if isinstance(e, Movement)]
    other = [*moves[:-1], msgspec.structs.replace(moves[-1], episode=moves[-1].episode + 1)]
    cases = {
        "changed": (frame(Movement, other), "does not hold its movement messages"),
        "short": (frame(Movement, moves[:-1]), "rows for"),
        "columns": (frame(Movement, moves).drop("kind"), "its columns are"),
    }
    for label, (df, why) in cases.items():
        arc = read_archive(path)
        arc.attachments = {**arc.attachments, "tables/movements.parquet": to_parquet(df)}
        with pytest.raises(ArchiveError, match=why):
            arc.check()
        if label != "changed":  # the tables check the copy's shape; its rows are verify's (Archive.check)
            with pytest.raises(ArchiveError, match=why):
                tables([arc])
    arc = read_archive(path)
    arc.attachments = {k: v for k, v in arc.attachments.items() if k != "tables/splits.parquet"}
    with pytest.raises(ArchiveError, match="partial"):
        tables([arc])


def test_rerun_cli_reads_the_archive(recorded):
    path, _ = recorded
    rerun = Path(sys.executable).parent / "rerun"
    res = subprocess.run([str(rerun), "mcap", "info", str(path)], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert "movement" in res.stdout and "jsonschema" in res.stdout


@pytest.mark.parametrize("fraction", [0.0003, 0.3, 0.55, 0.8, 0.9999])
def test_truncated_archive_reads_back_to_its_last_flush(recorded, tmp_path, fraction):
    path, events = recorded
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: max(9, int(len(data) * fraction))])
    arc = read_archive(cut)
    assert not arc.complete
    assert "incomplete" in arc.problem and str(cut) in arc.problem
    got = arc.events()
    assert got == events[: len(got)]  # a prefix of the run
    n_moves = sum(isinstance(e, Movement) for e in got)
    assert n_moves % 500 == 0 or n_moves == 2500  # whole flushed chunks only
    tabs = tables([arc])
    assert tabs["runs"]["complete"].to_list() == [False]


@pytest.mark.parametrize("where", [0.02, 0.25, 0.5, 0.75, 0.995])
def test_flipped_byte_is_a_clear_error(recorded, tmp_path, where):
    path, _ = recorded
    data = bytearray(path.read_bytes())
    data[int(len(data) * where)] ^= 0x20
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    with pytest.raises(ArchiveError, match=f"{bad} is corrupt"):
        read_archive(bad)


def test_not_an_archive(tmp_path):
    f = tmp_path / "x.mcap"
    f.write_text("hello")
    with pytest.raises(ArchiveError, match="not an MCAP archive"):
        read_archive(f)
    with pytest.raises(ArchiveError, match="no such archive"):
        read_archive(tmp_path / "missing.mcap")


def test_tables_equal_what_the_run_logged(recorded):
    path, events = recorded
    t = tables([read_archive(path)])
    assert set(t) == set(TABLE_NAMES)
    for name, sch in schemas().items():
        assert dict(t[name].schema) == sch, name
    moves = [e for e in events if isinstance(e, Movement)]
    m = t["movements"]
    assert m.height == len(moves) == 2500
    assert m["index"].to_list() == [e.index for e in moves]
    assert [tuple(p) for p in m["policy"].to_list()] == [e.policy for e in moves]
    assert [tuple(v) for v in m["value"].to_list()] == [e.value for e in moves]
    fin = next(e for e in events if isinstance(e, RunFinished))
    r = t["runs"].row(0, named=True)
    assert r["run"] == "sgim-acts-s5" and r["complete"] and r["final_mean_error"] == fin.final_mean_error
    ev = t["evaluations"].filter(pl.col("kind") == "mean")
    assert ev["movement"].to_list() == list(range(0, 2501, 250))
    d = t["decisions"]
    assert (
        d.filter(pl.col("method") == "autonomous")["teacher"].null_count()
        == d.filter(pl.col("method") == "autonomous").height
    )


def test_every_event_type_has_a_json_schema():
    for cls in set(EVENT_TYPES) - set(CORE_TYPES):  # on demand (a person teacher's): from version 4 on only
        assert json_schema(cls)["$id"].endswith("/v4")
        with pytest.raises(ValueError, match="from schema version 4 on"):
            json_schema(cls, 3)
    for cls in CORE_TYPES:
        s, v3 = json_schema(cls), json_schema(cls, 3)
        assert s["$id"].endswith("/v4") and s["additionalProperties"] is False
        assert s["title"] == v3["title"] == f"sgim_repro.{cls.__name__}"
        v2, v1 = json_schema(cls, 2), json_schema(cls, 1)  # version 2 changed the clock alone: the same fields
        assert v1["$id"].endswith("/v1") and {**v1, "$id": v2["$id"]} == v2
        assert set(s["required"]) == set(s["properties"]) == set(cls.__struct_fields__)
        # version 3 changed the float vectors alone: strings (packed), every other field as before
        vec = set(vector_fields(cls))
        assert {k: v for k, v in v3["properties"].items() if k not in vec} == {
            k: v for k, v in v2["properties"].items() if k not in vec
        }
        # version 4 renamed the fields of RENAMED alone
        old = {RENAMED.get(cls.TOPIC, {}).get(k, k) for k in s["properties"]}
        assert old == set(v3["properties"])
        for name in vec:
            assert v2["properties"][name] == {"type": "array", "items": {"type": "number"}}
            for v in (s, v3):
                assert (
                    v["properties"][name]["type"] == "string" and v["properties"][name]["contentEncoding"] == "base64"
                )
    assert vector_fields(Movement) == ("policy", "value") and vector_fields(Evaluation) == ()
    assert "movement" not in {f for cls in EVENT_TYPES for f in cls.__struct_fields__}


def test_run_dir_never_overwritten_and_killed_run_is_incomplete(world, tmp_path):
    cfg = RunConfig(algorithm="sagg-riac", movements=300)
    run_to_dir(cfg, 0, tmp_path, world=world)
    with pytest.raises(RunExistsError, match="--force"):
        run_to_dir(cfg, 0, tmp_path, world=world)

    class Boom(Exception):
        pass

    def explode(done, total):
        if done >= 150:
            raise Boom

    with pytest.raises(Boom):
        run_to_dir(cfg, 1, tmp_path, world=world, progress=explode)
    d = tmp_path / run_dir_name(cfg, 1)
    assert json.loads((d / "manifest.json").read_text())["complete"] is False
    arc = read_archive(d / "events.mcap")
    assert not arc.complete and "incomplete" in arc.problem


def test_verify_identical_and_names_the_first_difference(world, tmp_path):
    cfg = RunConfig(algorithm="emulation-2", movements=200)
    d = run_to_dir(cfg, 3, tmp_path, world=world).path
    assert d == tmp_path / run_dir_name(cfg, 3)
    res = verify(d)
    assert res.identical and res.first_difference is None
    # tamper: rewrite the archive with one movement's outcome changed
    arc = read_archive(d / "events.mcap")
    evs = arc.events()
    i = next(k for k, e in enumerate(evs) if isinstance(e, Movement) and e.index == 42)
    e = evs[i]
    evs[i] = Movement(
        index=e.index, episode=e.episode, policy=e.policy, kind=e.kind, value=(e.value[0] + 1e-9, e.value[1])
    )
    (d / "events.mcap").unlink()
    sink = McapSink(d / "events.mcap")
    for ev in evs:
        sink.emit(ev)
    sink.close()
    res = verify(d)
    assert not res.identical
    assert res.first_difference["index"] == i and res.first_difference["topic"] == "movement"


def test_copied_run_dir_reads_the_same(recorded, tmp_path):
    path, events = recorded
    shutil.copy(path, tmp_path / "events.mcap")
    assert read_archive(tmp_path / "events.mcap").events() == events


def test_strict_end_of_file(recorded, tmp_path):
    path, events = recorded
    data = path.read_bytes()
    for name, blob, why in [
        ("appended.mcap", data + bytes(64), "64 unexpected byte(s) follow its MCAP footer"),
        ("short1.mcap", data[:-1], "cut 1 byte(s) short, inside its closing MCAP magic"),
        ("short8.mcap", data[:-8], "cut 8 byte(s) short"),
        ("short9.mcap", data[:-9], "the file was cut"),
    ]:
        f = tmp_path / name
        f.write_bytes(blob)
        arc = read_archive(f)
        assert not arc.complete and why in arc.problem and str(f) in arc.problem
        assert arc.events() == events  # the records before the damage are whole
    (tmp_path / "empty.mcap").write_bytes(b"")
    arc = read_archive(tmp_path / "empty.mcap")
    assert not arc.complete and arc.n_events == 0 and "incomplete" in arc.problem


def test_appended_archive_is_not_blamed_on_the_mcap_library(world, tmp_path):
    cfg = RunConfig(algorithm="random", movements=100)
    d = run_to_dir(cfg, 0, tmp_path, world=world).path
    with open(d / "events.mcap", "ab") as f:
        f.write(b"\0" * 64)
    res = verify(d)
    assert not res.identical
    assert any("64 unexpected byte(s)" in c for c in res.causes)
    assert not any("MCAP library" in c for c in res.causes)


def test_a_run_interrupted_midway_is_finalised_as_an_incomplete_prefix(world, tmp_path):
    import signal

    from sgim_repro.run_dirs import RunInterrupted

    cfg = RunConfig(algorithm="sagg-riac", movements=3000)

    def ctrl_c(done, total):
        if done >= 1234:
            raise KeyboardInterrupt

    with pytest.raises(RunInterrupted) as info:
        run_to_dir(cfg, 2, tmp_path, world=world, progress=ctrl_c)
    exc = info.value
    assert exc.signum == signal.SIGINT and exc.exit_code == 130 and exc.movements >= 1234
    assert f"interrupted by SIGINT at movement {exc.movements} of 3000" in exc.message()
    d = tmp_path / run_dir_name(cfg, 2)
    arc = read_archive(d / "events.mcap")
    assert not arc.complete and f"interrupted by SIGINT at movement {exc.movements}" in arc.problem
    assert len(arc.raw["movement"]) == exc.movements  # nothing lost, although flush_every is 1000
    m = json.loads((d / "manifest.json").read_text())
    assert m["complete"] is False and m["interrupted"] == {"signal": "SIGINT", "movements": str(exc.movements)}
    mem = MemorySink()
    run(cfg, 2, mem, world=world)
    assert arc.events() == mem.events[: arc.n_events]  # the run's own prefix


def test_the_movement_budget_has_a_documented_maximum():
    from sgim_repro.config import MAX_MOVEMENTS, ConfigError

    assert RunConfig(movements=MAX_MOVEMENTS).movements == MAX_MOVEMENTS
    with pytest.raises(ConfigError, match="between 1 and 1_000_000"):
        RunConfig(movements=10**23)


def test_verify_names_config_fields_an_older_archive_predates():
    """An archive made before config fields were added (the shipped quick@1 dataset) re-runs at their
    defaults: verify says so, and finds no other difference."""
    from sgim_repro.archive.verify import added_fields, verify
    from sgim_repro.datasets import load

    arc = next(a for a in load("quick@1").archives() if a.path.parent.name == "sgim-acts-s0")
    res = verify(arc.path.parent)
    assert not res.identical and res.first_difference is None
    assert any("predates" in c and "learner.young_interest='zero'" in c and "alone" in c for c in res.causes)
    assert added_fields({"a": 1, "b": {"c": 2}}, {"a": 1, "b": {"c": 2, "d": 3}, "e": 4}) == {"b.d": 3, "e": 4}


def test_the_records_decoding_recipe_runs():
    """docs/record.md's numpy decoder of a packed vector gives the floats it says."""
    import re

    text = (Path(__file__).resolve().parents[1] / "docs" / "record.md").read_text()
    code = re.search(r"```python\n(.*?)```", text, re.S).group(1)
    scope: dict = {}
    exec(code, scope)
    assert scope["unpack"]("AAAAAAAAAAAAAAAA8AA/wA==").tolist() == [1.0, -2.0]
    v = (0.1, -0.0, 5e-324, 3.0)
    assert scope["unpack"](pack_vector(v)).tolist() == list(v)
