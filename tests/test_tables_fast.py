"""The chunk-level reader, the tables built from columns, and the tables' Parquet cache (issue 14, items 1-2).

* The fast walk reads what mcap's stream reader reads: the same archive or the same error, on whole files and
  on files cut, flipped and appended to at random offsets.
* The tables equal those of the previous table builder (kept below, verbatim, as the reference) over the
  previous reader's archives: a tabletop sgim-acts run, a reach run, a truncated archive, a sweep (two runs
  with the same algorithm and seed), a part of the shipped quick dataset; also with tiny decoding batches.
* The canonical decoder equals ``read_ndjson`` where it applies and hands over where it does not, with each of
  its two passes (the C extension's and polars' regular expressions: the ``scan`` fixture); the two take the
  same messages and give the same frames.
* A dataset's second load reads its cached tables; another archive or another table-code version misses the
  cache; a truncated or garbage cached file is rebuilt with a warning, never an error.
"""

from __future__ import annotations

import io
import os
import random
import types
import typing
from pathlib import Path

import polars as pl
import pytest

from sgim_repro.archive import columns
from sgim_repro.archive import reader as R
from sgim_repro.archive import tables as T
from sgim_repro.archive.writer import McapSink
from sgim_repro.datasets import build, load
from sgim_repro.datasets import format as dsformat
from sgim_repro.datasets.format import TableCacheWarning
from sgim_repro.events import Decision, Movement
from sgim_repro.experiment import RunConfig, load_world, run
from sgim_repro.runner import run_to_dir


# ----- the previous reader and table builder, as references ------------------------------------------------------
def reference_read(blob: bytes, p: Path) -> R.Archive:
    """read_archive_bytes with mcap's stream reader walking every record (the previous reader)."""
    if blob[: len(R.MAGIC)] != R.MAGIC:
        return R.read_archive_bytes(blob, p)  # decided before any walk
    return R._finish(blob, p, R._reference_walk(blob, p))


def _old_event_frame(arc, cls):
    schema = columns.event_schema(cls)
    msgs = arc.raw.get(cls.TOPIC, [])
    if not msgs:
        return pl.DataFrame(schema=schema)
    blob = b"\n".join(msgs)
    try:
        df = pl.read_ndjson(io.BytesIO(blob), schema=schema)
    except pl.exceptions.PolarsError as exc:
        why = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
        raise R.ArchiveError(f"{arc.path}: its {cls.TOPIC} messages do not match their schema: {why}") from None
    nullable = {
        n for n, tp in typing.get_type_hints(cls).items() if typing.get_origin(tp) in (typing.Union, types.UnionType)
    }
    bad = [] if df.height == len(msgs) else [f"{len(msgs)} messages but {df.height} rows"]
    for name, dtype in schema.items():
        col = df[name]
        if name not in nullable and col.null_count():
            bad.append(f"{name} missing or null in {col.null_count()} message(s)")
        elif isinstance(dtype, pl.List) and (col.list.len() - col.list.drop_nulls().list.len()).sum():
            bad.append(f"{name} holds a non-number")
        elif dtype == pl.String() and name not in nullable and blob.count(f'"{name}":"'.encode()) != len(msgs):
            bad.append(f"{name} is not a string in every message")
    if bad:
        raise R.ArchiveError(f"{arc.path}: its {cls.TOPIC} messages do not match their schema: {'; '.join(bad)}")
    return df


def old_tables(archives):
    """The table builder before issue 14 (one read_ndjson per archive and table, Python rows elsewhere)."""
    sch = T.schemas()
    parts = {n: [] for n in T.TABLE_NAMES}
    archives = list(archives)
    for arc, rid in zip(archives, T.run_ids(archives), strict=True):
        st = arc.started()
        key = [  # issue 15: every table has the run's algorithm and seed after its run column
            pl.lit(rid, pl.String).alias("run"),
            pl.lit(st.algorithm if st else None, pl.String).alias("algorithm"),
            pl.lit(st.seed if st else None, pl.Int64).alias("seed"),
        ]
        for name, cls in T.EVENT_TABLES.items():
            df = _old_event_frame(arc, cls)
            parts[name].append(df.select(*key, pl.all()))
        rows = []
        for e in arc.messages("evaluation"):
            k = (rid, st.algorithm if st else None, st.seed if st else None)
            for kind, err in sorted(e["errors"].items()):
                rows.append((*k, e["movement"], e["episode"], kind, err))
            rows.append((*k, e["movement"], e["episode"], "mean", e["mean_error"]))
        parts["evaluations"].append(pl.DataFrame(rows, schema=sch["evaluations"], orient="row"))
        fin = arc.message("run_finished", 0) if arc.raw.get("run_finished") else None
        parts["runs"].append(
            pl.DataFrame(
                [
                    {
                        "run": rid,
                        **{k: getattr(st, k) if st else None for k in T.RUN_FIELDS},
                        "complete": arc.complete,
                        "movements": fin["movements"] if fin else len(arc.raw.get("movement", [])),
                        "episodes": fin["episodes"] if fin else len(arc.raw.get("episode", [])),
                        "final_mean_error": fin["final_mean_error"] if fin else None,
                    }
                ],
                schema=sch["runs"],
            )
        )
    return {n: pl.concat(v) if v else pl.DataFrame(schema=sch[n]) for n, v in parts.items()}


def same_archive(a: R.Archive, b: R.Archive) -> None:
    assert (a.path, a.metadata, a.complete, a.problem, a.n_events) == (
        b.path,
        b.metadata,
        b.complete,
        b.problem,
        b.n_events,
    )
    assert a.raw == b.raw and a._order == b._order and a.counts() == b.counts()


def same_tables(got: dict, want: dict) -> None:
    assert list(got) == list(T.TABLE_NAMES)
    for name in T.TABLE_NAMES:
        assert got[name].schema == want[name].schema, name
        assert got[name].equals(want[name]), name


def as_version(path: Path, version: int, root: Path) -> Path:
    """The archive's events re-written in schema ``version`` to ``root/<its folder>/events.mcap`` (what the
    previous builder, which knows no packed vectors, reads as the reference)."""
    out = root / path.parent.name / "events.mcap"
    out.parent.mkdir(parents=True)
    sink = McapSink(out, flush_every=50, schema_version=version)
    for e in R.read_archive(path).events():
        sink.emit(e)
    sink.close()
    return out


# ----- fixtures -------------------------------------------------------------------------------------------------
NOT_BUILT = "the C extension sgim_repro.archive._scan was not built (no C compiler at install)"


@pytest.fixture(params=["c", "regex"])
def scan(request, monkeypatch):
    """The canonical decoder's pass: the C extension's (skipped where it was not built) or the regexes'."""
    if request.param == "c":
        if columns._scan is None:
            pytest.skip(NOT_BUILT)
        monkeypatch.setattr(columns, "SCAN", columns._scan)
    else:
        monkeypatch.setattr(columns, "SCAN", None)
    return request.param


@pytest.fixture(scope="module")
def runs(world, tmp_path_factory):
    """Archives (path -> bytes): tabletop sgim-acts (chunks of 50 movements), reach sagg-riac, a sweep pair."""
    d = tmp_path_factory.mktemp("fastruns")
    out = {}
    for name, cfg, seed, w in [
        ("sgim-acts", RunConfig(algorithm="sgim-acts", movements=300, eval_every=100), 3, world),
        ("reach", RunConfig(algorithm="sagg-riac", env="reach", movements=300, eval_every=100), 0, None),
        ("sweep-a", RunConfig(algorithm="random", movements=120, eval_every=60), 1, world),
        ("sweep-b", RunConfig(algorithm="random", movements=150, eval_every=50), 1, world),
    ]:
        (d / name).mkdir()
        sink = McapSink(d / name / "events.mcap", flush_every=50)
        run(cfg, seed, sink, world=w or load_world(cfg))
        sink.close()
        out[name] = d / name / "events.mcap"
    return out


# ----- the fast walk reads what the stream reader reads ---------------------------------------------------------
def outcome(read, blob: bytes, p: Path):
    try:
        return read(blob, p)
    except R.ArchiveError as exc:
        return str(exc)


def test_fast_walk_takes_the_fast_path_on_whole_and_cut_archives(runs, monkeypatch):
    calls = []
    monkeypatch.setattr(R, "_reference_walk", lambda *a: calls.append(a) or pytest.fail("fell back"))
    blob = runs["sgim-acts"].read_bytes()
    assert R.read_archive_bytes(blob, runs["sgim-acts"]).complete
    arc = R.read_archive_bytes(blob[: len(blob) // 2], runs["sgim-acts"])  # cut inside a chunk
    assert not arc.complete and "the file was cut" in arc.problem and arc.count("movement") % 50 == 0
    assert not calls


@pytest.mark.parametrize("name", ["sgim-acts", "reach"])
def test_fast_walk_equals_the_stream_reader_on_damaged_files(runs, name):
    blob = runs[name].read_bytes()
    p = runs[name]
    rng = random.Random(14)
    cases = [blob, blob + b"junk", blob + blob[:100]]
    cases += [blob[: rng.randrange(len(blob))] for _ in range(60)]
    cases += [blob[:-k] for k in range(1, 30)]
    summary = blob.rindex(b"\x0f")  # about where the data section ends (a data-end record's opcode)
    for lo, hi in [(0, len(blob)), (0, 1200), (summary - 200, len(blob))]:  # anywhere, the header, the summary
        for _ in range(60):
            b = bytearray(blob)
            b[rng.randrange(max(lo, 0), hi)] ^= rng.randrange(1, 256)
            cases.append(bytes(b))
    for case in cases:
        fast, ref = outcome(R.read_archive_bytes, case, p), outcome(reference_read, case, p)
        if isinstance(ref, str) or isinstance(fast, str):
            assert fast == ref
        else:
            same_archive(fast, ref)


# ----- tables: the same as the previous builder's ---------------------------------------------------------------
def test_tables_equal_the_previous_builder_on_tabletop_reach_cut_and_sweep_archives(runs, tmp_path):
    blob = runs["sgim-acts"].read_bytes()
    cut = tmp_path / "cut" / "events.mcap"
    cut.parent.mkdir()
    cut.write_bytes(blob[: int(len(blob) * 0.6)])
    paths = [runs["sgim-acts"], runs["reach"], cut, runs["sweep-a"], runs["sweep-b"]]
    new = T.tables([R.read_archive(p) for p in paths])
    v2 = [as_version(p, 2, tmp_path / "v2") for p in paths]  # the previous builder reads unpacked vectors
    old = old_tables([reference_read(p.read_bytes(), p) for p in v2])
    same_tables(new, old)
    same_tables(T.tables([R.read_archive(p) for p in v2]), old)
    assert new["runs"]["complete"].to_list() == [True, True, False, True, True]
    assert new["runs"]["run"].n_unique() == 4  # the sweep pair named apart by config hash (the cut run twice)
    for p, q in zip(paths, v2, strict=True):  # one at a time too
        same_tables(T.tables([R.read_archive(p)]), old_tables([reference_read(q.read_bytes(), q)]))


def test_tables_equal_the_previous_builder_on_the_shipped_quick_dataset(scan):
    ds = load("quick", cache=False)
    arcs = ds.archives()[::8]  # nine runs, one per algorithm
    same_tables(T.tables(arcs), old_tables([reference_read(a.path.read_bytes(), a.path) for a in arcs]))


def test_every_table_carries_its_runs_algorithm_and_seed():
    """Issue 15: no analysis needs a join with the runs table to group by algorithm or seed."""
    t = load("quick", cache=False).tables()
    runs = t["runs"].select("run", "algorithm", "seed")
    for name, df in t.items():
        assert df.columns[:3] == ["run", "algorithm", "seed"], name
        keys = df.select(runs.columns).unique()
        assert keys.join(runs, on=runs.columns, how="anti").height == 0, name  # each row: its run's own
        if name not in ("demonstrations", "splits"):  # (runs without teachers, or without splits, have none)
            assert keys.sort("run").equals(runs.sort("run")), name
    assert t["movements"].group_by("algorithm").len()["len"].to_list() == [16_000] * 9


def test_tiny_batches_give_the_same_tables(runs, monkeypatch, tmp_path):
    arcs = [R.read_archive(p) for p in runs.values()]
    arcs.insert(2, R.read_archive(as_version(runs["sgim-acts"], 2, tmp_path)))  # encodings alternate
    want = T.tables(arcs)
    monkeypatch.setattr(T, "BATCH", 700)  # a few messages per call, batches across and within archives
    monkeypatch.setattr(T, "BATCH_MAX", 700)  # a fixed bound
    same_tables(T.tables(arcs), want)
    assert T.tables(iter(arcs), only=["movements"]).keys() == {"runs", "movements", "evaluations"}


def test_the_batches_grow_with_the_bytes_decoded(runs, monkeypatch, tmp_path):
    """The pending bound: BATCH at first, then a BATCH_SHARE-th of the message bytes handed to decoding, at
    most BATCH_MAX; the tables are those of one batch whatever the bound."""
    b = T._Builder(set(T.TABLE_NAMES))
    assert b._bound() == T.BATCH
    b.decoding = 3 * T.BATCH * T.BATCH_SHARE
    assert b._bound() == 3 * T.BATCH
    b.decoding = 10**12
    assert b._bound() == T.BATCH_MAX
    paths = [*runs.values(), as_version(runs["sgim-acts"], 2, tmp_path)]
    monkeypatch.setattr(T, "BATCH", 10**9)
    monkeypatch.setattr(T, "BATCH_MAX", 10**9)
    want = T.tables([R.read_archive(p) for p in paths])  # each table in one batch
    sizes = []
    real = T._Builder._flush
    monkeypatch.setattr(T._Builder, "_flush", lambda self, n: sizes.append(self.size[n]) or real(self, n))
    monkeypatch.setattr(T, "BATCH", 600)
    monkeypatch.setattr(T, "BATCH_SHARE", 4)
    monkeypatch.setattr(T, "BATCH_MAX", 40_000)
    longest = max(len(m) for p in paths for m in R.read_archive(p).raw["movement"])
    for arcs in (paths, [R.read_archive(p) for p in paths]):
        sizes.clear()
        same_tables(T.tables(arcs), want)
        batches = [n for n in sizes if n]
        assert min(batches[:3]) < 2_000 and max(batches) > 20_000
        if arcs is not paths:  # an archive's messages are sliced to the bound (a file's come a chunk at a time)
            assert max(batches) <= 40_000 + longest


def test_tables_of_paths_read_chunk_by_chunk_equal_those_of_archives(runs, tmp_path, monkeypatch, scan):
    streamed = []
    real = R.read_archive_streaming
    monkeypatch.setattr(T, "read_archive_streaming", lambda *a: streamed.append(real(*a)) or streamed[-1])
    blob = runs["sgim-acts"].read_bytes()
    files = {
        "cut": blob[: int(len(blob) * 0.6)],
        "flipped": blob[:3000] + bytes([blob[3000] ^ 1]) + blob[3001:],  # corrupt: the reference walk's error
        "foreign": blob.replace(b"sgim-repro", b"other-tool", 1),  # its profile: not ours
    }
    for name, data in files.items():
        (tmp_path / name).mkdir()
        (tmp_path / name / "events.mcap").write_bytes(data)
    paths = [*runs.values(), tmp_path / "cut" / "events.mcap"]
    monkeypatch.setattr(T, "BATCH", 5000)  # several batches within an archive
    monkeypatch.setattr(T, "BATCH_MAX", 5000)  # a fixed bound
    same_tables(T.tables(paths), T.tables([R.read_archive(p) for p in paths]))
    assert all(a is not None for a in streamed)  # every one read chunk by chunk
    for name in ("flipped", "foreign"):
        p = tmp_path / name / "events.mcap"
        with pytest.raises(R.ArchiveError) as want:
            R.read_archive(p)
        with pytest.raises(R.ArchiveError) as got:
            T.tables([runs["reach"], p])
        assert str(got.value) == str(want.value)


def handmade(out: Path, src: R.Archive, messages, **writer) -> Path:
    """An archive written by mcap's own Writer with sgim-repro's channels and schemas and ``src``'s metadata:
    ``messages`` ``(sequence, topic, data)`` in the order given (``writer``: the Writer's options)."""
    from mcap.writer import CompressionType, Writer

    from sgim_repro.config import canonical_json
    from sgim_repro.events import EVENT_TYPES, json_schema

    out.parent.mkdir()
    with open(out, "wb") as f:
        w = Writer(f, compression=CompressionType.ZSTD, **writer)
        w.start(profile="sgim-repro", library="test")
        ch = {}
        for cls in EVENT_TYPES:
            sch = json_schema(cls)
            ch[cls.TOPIC] = w.register_channel(
                cls.TOPIC, "json", w.register_schema(sch["title"], "jsonschema", canonical_json(sch).encode())
            )
        for name, meta in src.metadata.items():
            w.add_metadata(name, meta)
        for seq, topic, data in messages:
            w.add_message(ch[topic], log_time=seq, publish_time=seq, data=data, sequence=seq)
        w.finish()
    return out


def test_a_file_read_whole_after_all_leaves_the_shared_batches_as_they_were(runs, tmp_path, monkeypatch):
    """Small files share decoding batches; a file found, late, not to stream (two messages out of sequence
    order near its end) has its rows taken out of the batches and parts decoded so far, then is read whole."""
    src = R.read_archive(runs["sgim-acts"])
    order = [(seq, topic, src.raw[topic][i]) for seq, topic, i in src._order]
    order[-3], order[-2] = order[-2], order[-3]  # the file order; the sequences stay
    out = handmade(tmp_path / "swapped" / "events.mcap", src, order, chunk_size=4096)
    streamed = []
    real = R.read_archive_streaming
    monkeypatch.setattr(T, "read_archive_streaming", lambda *a: streamed.append(real(*a)) or streamed[-1])
    monkeypatch.setattr(T, "BATCH", 3000)  # batches flushed inside the swapped file, holding its neighbours' rows
    monkeypatch.setattr(T, "BATCH_MAX", 3000)  # a fixed bound
    paths = [runs["reach"], out, runs["sweep-a"]]
    same_tables(T.tables(paths), T.tables([R.read_archive(p) for p in paths]))
    assert [a is None for a in streamed] == [False, True, False]


def undecodable(path: Path, out: Path, swap: bool = False) -> Path:
    """``path``'s archive written again by :func:`handmade` with its eighth movement's policy a string
    (``swap``: and two messages near its end out of sequence order, so that it cannot be read chunk by chunk)."""
    src = R.read_archive(path)
    messages = []
    for seq, (_, topic, i) in enumerate(src._order):
        data = src.raw[topic][i]
        if topic == "movement" and i == 7:
            data = data.replace(b'"policy":', b'"policy":"x","y":')
        messages.append((seq, topic, data))
    if swap:
        messages[-3], messages[-2] = messages[-2], messages[-3]
    return handmade(out, src, messages, chunk_size=4096)


def test_a_message_that_does_not_decode_is_named_when_read_chunk_by_chunk(runs, tmp_path):
    out = undecodable(runs["reach"], tmp_path / "bad" / "events.mcap")
    with pytest.raises(R.ArchiveError, match=rf"{out}: its movement messages do not match their schema") as a:
        T.tables([R.read_archive(out)])
    with pytest.raises(R.ArchiveError) as b:
        T.tables([out])
    assert str(a.value) == str(b.value)


def test_message_views_are_the_messages_in_place(scan):
    import numpy as np

    msgs = [DECISION % (b"[1,2]", b"null"), DECISION % (b"[0.5]", b"3")]
    data = b"\x00" * 31 + msgs[0] + b"\x01" * 31 + msgs[1] + b"\x02" * 5
    start = np.array([31, 62 + len(msgs[0])])
    end = start + [len(m) for m in msgs]
    views = columns.message_views(data, start, end)
    assert views.dtype == pl.Binary and views.to_list() == msgs
    assert columns.decode_canonical(views, Decision).equals(columns.decode_canonical(msgs, Decision))
    assert columns.checked_ndjson(views, Decision, Path("x")).equals(columns.checked_ndjson(msgs, Decision, Path("x")))
    assert columns.message_views(data, start, start + np.array([len(msgs[0]), 12])) is None  # 12 bytes: inline
    assert columns.message_views(memoryview(data), start, end) is None
    assert columns.message_views(data, start[:0], end[:0]) is None


@pytest.mark.parametrize("decoders", [0, 1, 2])
def test_decoding_threads_give_the_same_tables(runs, tmp_path, monkeypatch, decoders, scan):
    paths = [*runs.values(), as_version(runs["sgim-acts"], 2, tmp_path)]  # encodings alternate
    want = T.tables([R.read_archive(p) for p in paths], decoders=0)
    monkeypatch.setattr(T, "BATCH", 2000)  # many batches in flight, within and across archives
    monkeypatch.setattr(T, "BATCH_MAX", 2000)  # a fixed bound
    viewed = []
    monkeypatch.setattr(T, "message_views", lambda *a: viewed.append(columns.message_views(*a)) or viewed[-1])
    same_tables(T.tables(paths, decoders=decoders), want)
    assert any(v is not None for v in viewed)  # the chunks' main topics viewed in place
    same_tables(T.tables([R.read_archive(p) for p in paths], decoders=decoders), want)
    with pytest.raises(ValueError, match=r"decoders must be 0 or more \(got -1\)"):
        T.tables(paths, decoders=-1)


@pytest.mark.parametrize("decoders", [0, 2])
def test_an_archive_that_does_not_decode_is_named_before_a_later_one_that_does_not_read(runs, tmp_path, decoders):
    bad = undecodable(runs["reach"], tmp_path / "bad" / "events.mcap")
    blob = runs["sgim-acts"].read_bytes()
    (tmp_path / "flipped").mkdir()
    flipped = tmp_path / "flipped" / "events.mcap"
    flipped.write_bytes(blob[:3000] + bytes([blob[3000] ^ 1]) + blob[3001:])
    with pytest.raises(R.ArchiveError, match=rf"{bad}: its movement messages do not match"):
        T.tables([runs["sweep-a"], bad, flipped], decoders=decoders)  # bad's movements still pending at flipped
    with pytest.raises(R.ArchiveError, match=f"{flipped}"):
        T.tables([runs["sweep-a"], flipped, bad], decoders=decoders)


@pytest.mark.parametrize("decoders", [0, 2])
def test_a_failed_batch_shared_with_a_file_read_whole_after_all_still_fails(runs, tmp_path, monkeypatch, decoders):
    """A batch holding a bad archive's rows and a later file's fails; the later file, found not to stream, is
    taken out of it and read whole: the batch, decoded again without it, still names the bad archive."""
    bad = undecodable(runs["reach"], tmp_path / "bad" / "events.mcap")
    swapped = undecodable(runs["sweep-a"], tmp_path / "swapped" / "events.mcap", swap=True)
    good = R.read_archive(runs["sweep-a"])
    # the swapped copy's movement 7 does not decode either: its own error once it is read whole, unless bad's first
    monkeypatch.setattr(T, "BATCH", 3000)
    monkeypatch.setattr(T, "BATCH_MAX", 3000)
    with pytest.raises(R.ArchiveError, match=rf"{bad}: its movement messages do not match"):
        T.tables([bad, swapped], decoders=decoders)
    with pytest.raises(R.ArchiveError, match=rf"{swapped}: its movement messages do not match"):
        T.tables([runs["reach"], swapped, good], decoders=decoders)


# ----- the canonical decoder ------------------------------------------------------------------------------------
DECISION = (
    b'{"episode":1,"goal":%s,"kind":"throw","method":"mimicry","mode":"p2","movement":3,"region":0,'
    b'"strategy":"mimicry-0","teacher":%s}'
)


@pytest.mark.parametrize(
    "goal, teacher",
    [(b"[]", b"null"), (b"[1,-2.5e-3,0.0]", b"4"), (b"[-0.0,1E+2,123456789012345678]", b"0")],
)
def test_canonical_decoder_equals_read_ndjson(goal, teacher, scan):
    msgs = [DECISION % (goal, teacher), DECISION % (b"[0.5]", b"null")]
    fast = columns.decode_canonical(msgs, Decision)
    assert fast is not None and fast.equals(columns.checked_ndjson(msgs, Decision, Path("x")))


@pytest.mark.parametrize(
    "msg",
    [
        DECISION.replace(b'"kind":"throw"', b'"kind":"thr\\u00f6w"') % (b"[1]", b"1"),  # an escape
        DECISION.replace(b":", b": ") % (b"[1]", b"1"),  # spaces
        DECISION % (b"[1]", b"99999999999999999999"),  # beyond int64
        DECISION % (b"[01]", b"1"),  # not JSON
        DECISION % (b"[1]", b"1") + b"\n",
    ],
)
def test_canonical_decoder_hands_over_what_it_does_not_vouch_for(msg, scan):
    assert columns.decode_canonical([msg], Decision) is None
    try:
        want = columns.checked_ndjson([msg], Decision, Path("x"))
    except R.ArchiveError as exc:
        with pytest.raises(R.ArchiveError, match="do not match"):
            columns.decode([msg], Decision, Path("x"))
        assert "x: its decision messages" in str(exc)
    else:
        assert columns.decode([msg], Decision, Path("x")).equals(want)


def test_canonical_decoder_reads_movements_as_json_does(scan):
    import json

    msgs = [
        json.dumps(
            {"episode": 0, "index": i, "kind": "throw", "policy": [0.1 * i, -1e-7, 3.0], "value": [i / 7]},
            sort_keys=True,
            separators=(",", ":"),
        ).encode()
        for i in range(50)
    ]
    df = columns.decode_canonical(msgs, Movement)
    assert df["policy"].to_list() == [json.loads(m)["policy"] for m in msgs]
    assert df["value"].to_list() == [json.loads(m)["value"] for m in msgs]


EDIT_BYTES = b'"\\{}[],:-+.eE019 anlu=/A\x00\x1f\x7f\xc3'


def edited(msg: bytes, rng: random.Random) -> bytes:
    """``msg`` with one byte replaced, deleted or inserted (bytes that matter to JSON and to base64)."""
    i = rng.randrange(len(msg))
    b = bytes([rng.choice(EDIT_BYTES)])
    return rng.choice([msg[:i] + b + msg[i + 1 :], msg[:i] + msg[i + 1 :], msg[:i] + b + msg[i:]])


@pytest.mark.parametrize("version", [2, 3])
def test_the_canonical_decoder_takes_exactly_the_canonical_form(runs, tmp_path, version, scan):
    """Single-byte edits of real messages of every table: the canonical decoder takes a message if and only
    if it matches the canonical pattern in full and the general decoder reads it, and then gives the same row;
    one edited message in a batch sends the whole batch on."""
    import re

    arc = R.read_archive(as_version(runs["sgim-acts"], version, tmp_path))
    rng = random.Random(version)
    tried = set()
    for cls in T.EVENT_TABLES.values():
        if not arc.count(cls.TOPIC):
            continue
        tried.add(cls.TOPIC)
        packed = cls.TOPIC in arc.packed
        assert packed == (version == 3 and bool(columns.vector_fields(cls)))
        pattern = columns._canonical_form(cls, packed)[0]
        good = arc.raw[cls.TOPIC][:40]
        taken = 0
        for _ in range(200):
            m = edited(rng.choice(good), rng)
            fast = columns.decode_canonical([m], cls, packed)
            try:
                want = columns.checked_ndjson([m], cls, Path("x"), packed)
            except R.ArchiveError:
                want = None
            try:
                canonical = re.fullmatch(pattern, m.decode("utf-8")) is not None
            except UnicodeDecodeError:
                canonical = False
            assert (fast is not None) == (canonical and want is not None), (cls.TOPIC, m)
            if fast is not None:
                taken += 1
                assert fast.equals(want), (cls.TOPIC, m)
                mixed = [*good[:5], m, *good[5:10]]
                assert columns.decode_canonical(mixed, cls, packed).equals(
                    columns.checked_ndjson(mixed, cls, Path("x"), packed)
                )
            else:
                assert columns.decode_canonical([*good[:5], m, *good[5:10]], cls, packed) is None
        assert 0 < taken < 200, cls.TOPIC  # some edits stay canonical (a digit for a digit), most do not
    assert tried >= {"decision", "demonstration", "movement", "episode", "interest"}


def _both_passes(msgs, cls, packed=False):
    """The canonical decoder's frame with the C pass and with the regexes (asserted equal), or None."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(columns, "SCAN", columns._scan)
        c = columns.decode_canonical(msgs, cls, packed)
        mp.setattr(columns, "SCAN", None)
        rx = columns.decode_canonical(msgs, cls, packed)
    assert (c is None) == (rx is None), (c, rx)
    if c is not None:
        assert c.schema == rx.schema and c.equals(rx)
    return c


needs_c = pytest.mark.skipif(columns._scan is None, reason=NOT_BUILT)


@pytest.mark.skipif(
    not os.environ.get("SGIM_REPRO_REQUIRE_C"), reason="SGIM_REPRO_REQUIRE_C is not set (.ci/run sets it)"
)
def test_the_c_extension_was_built_where_it_is_required():
    """On CI's machines (a C compiler at hand) the install builds the C pass: the C tests cannot skip there."""
    assert columns._scan is not None, "sgim_repro.archive._scan was not built: see the install's build log"


@needs_c
@pytest.mark.parametrize(
    ("teacher", "want"),
    [
        (b"9223372036854775807", 9223372036854775807),  # int64's bounds: parsed by the C pass, exactly
        (b"-9223372036854775808", -9223372036854775808),
        (b"9223372036854775808", None),  # beyond: the general decoder decides
        (b"-9223372036854775809", None),
        (b"18446744073709551616", None),
        (b"-0", 0),
        (b"null", "null"),
        (b"00", None),
        (b"1.0", None),  # an int? field takes integers only
    ],
)
def test_the_c_pass_reads_integers_as_the_regexes_and_polars_do(teacher, want):
    df = _both_passes([DECISION % (b"[1]", teacher)], Decision)
    if want is None:
        assert df is None
    else:
        assert df["teacher"].to_list() == [None if want == "null" else want]


@needs_c
@pytest.mark.parametrize(
    "goal",
    [
        b"[]",
        b"[0]",
        b"[-0.0,1e5,1E-5,1e+300,2.5e-308]",
        b"[1e999]",
        b"[1e1000]",
        b"[.5]",
        b"[1.]",
        b"[+1]",
        b"[1,]",
        b"[,1]",
        b"[1 ]",
        b"[0.1234567890123456789,12345678901234567890123]",
        b"[1e01]",
        b"[NaN]",
        b"[01]",
    ],
)
def test_the_c_pass_reads_numbers_as_the_regexes_do(goal):
    """JSON's numbers, exponents of at most 3 digits (1e1000: not canonical), texts over 12 bytes (kept in the
    data buffer) and under (inline in their views), and what is not a JSON number."""
    df = _both_passes([DECISION % (goal, b"1"), DECISION % (b"[2]", b"null")], Decision)
    ok = goal in (b"[]", b"[0]", b"[-0.0,1e5,1E-5,1e+300,2.5e-308]", b"[0.1234567890123456789,12345678901234567890123]")
    ok = ok or goal == b"[1e01]"  # JSON allows an exponent's leading zeros
    assert (df is not None) == ok
    if ok:
        import json

        assert df["goal"].to_list() == [json.loads(goal, parse_int=float), [2.0]]


def _strategy(tp):
    """A hypothesis strategy for an event field's type (any value the writer may meet)."""
    from hypothesis import strategies as st

    if tp is int:
        return st.integers(-(2**63), 2**63 - 1)
    if tp is float:
        return st.floats(allow_nan=False, allow_infinity=False)
    if tp is bool:
        return st.booleans()
    if tp is str:  # printable ASCII mostly (canonical); quotes, backslashes and others escaped by JSON (not)
        return st.text(st.sampled_from([*map(chr, range(32, 127)), "\n", "\u00e9", "\x7f"]), max_size=20)
    if typing.get_origin(tp) is tuple:
        return st.lists(_strategy(typing.get_args(tp)[0]), max_size=12).map(tuple)
    args = [a for a in typing.get_args(tp) if a is not type(None)]
    return st.one_of(st.none(), _strategy(args[0]))


@needs_c
@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("cls", list(T.EVENT_TABLES.values()), ids=lambda c: c.TOPIC)
def test_the_two_passes_and_the_general_decoder_agree_on_any_written_events(cls, version):
    """Random events of every table, written as the writer writes them (schema 2: vectors as numbers; 3:
    packed), extremes included (int64's bounds, the largest and smallest floats, -0.0, empty vectors, strings
    JSON escapes): both passes give the same frame or both refuse, and a frame is the general decoder's."""
    import dataclasses as dc

    from hypothesis import given, settings
    from hypothesis import strategies as st

    from sgim_repro.config import canonical_json
    from sgim_repro.events import message_fields

    hints = typing.get_type_hints(cls)
    event = st.builds(cls, **{f.name: _strategy(hints[f.name]) for f in dc.fields(cls)})
    packed = version == 3 and bool(columns.vector_fields(cls))

    @settings(max_examples=40, deadline=None, derandomize=True)
    @given(st.lists(event, min_size=1, max_size=8))
    def check(events):
        msgs = [canonical_json(message_fields(e, version)).encode() for e in events]
        df = _both_passes(msgs, cls, packed)
        seen.add(df is not None)
        if df is not None:
            assert df.equals(columns.checked_ndjson(msgs, cls, Path("x"), packed))

    seen = set()
    check()
    assert True in seen  # most batches are canonical (those with an escaped string are not)


@needs_c
def test_the_c_pass_takes_more_numbers_than_it_made_room_for():
    """Its room for the numbers' views is an estimate (a number per 8 bytes): one-digit numbers overflow it."""
    goals = [b"[" + b",".join([b"0", b"1"] * (250 * (i + 1))) + b"]" for i in range(3)]
    df = _both_passes([DECISION % (g, b"1") for g in goals], Decision)
    assert df["goal"].list.len().to_list() == [500, 1000, 1500]
    assert df["goal"].list.sum().to_list() == [250.0, 500.0, 750.0]


@needs_c
@pytest.mark.parametrize("kind", ["", "a", "x" * 12, "y" * 13, " !#$%&'()*+-./09:;<=>?@AZ[]^_`az{|}~", "x\\y", "\x7f"])
def test_the_c_pass_reads_strings_as_the_regexes_do(kind):
    """Every printable ASCII byte but the quote and the backslash, at the 12-byte line of Arrow's inline views;
    an escape or a control byte is not canonical."""
    msgs = [(DECISION % (b"[1]", b"1")).replace(b'"kind":"throw"', b'"kind":"' + kind.encode() + b'"')] * 3
    df = _both_passes(msgs, Decision)
    assert (df is not None) == ("\\" not in kind and "\x7f" not in kind)
    if df is not None:
        assert df["kind"].to_list() == [kind] * 3


@needs_c
def test_the_c_pass_reads_a_series_of_many_chunks_and_buffers_in_place(runs, tmp_path):
    """A binary series of several chunks (each viewing its own buffers: what a batch of chunk views is) gives
    the frame of its messages as a list; the list and the series give the same texts for each field."""
    import numpy as np

    arc = R.read_archive(runs["sgim-acts"])
    msgs = arc.raw["movement"][:60]
    parts = []
    for lo in range(0, 60, 20):
        data = b"-" * 17 + b"".join(msgs[lo : lo + 20])
        sizes = np.array([len(m) for m in msgs[lo : lo + 20]])
        end = 17 + np.cumsum(sizes)
        parts.append(columns.message_views(data, end - sizes, end))
    series = pl.concat(parts, rechunk=False)
    assert series.n_chunks() == 3
    packed = "movement" in arc.packed
    want = _both_passes(msgs, Movement, packed)
    assert want is not None and want.equals(_both_passes(series, Movement, packed))
    v2 = R.read_archive(as_version(runs["sgim-acts"], 2, tmp_path))  # the vectors' numbers as texts
    msgs = v2.raw["movement"][:60]
    want = _both_passes(msgs, Movement)
    assert want is not None and want.equals(_both_passes(pl.Series("m", msgs, pl.Binary), Movement))


@needs_c
def test_the_c_pass_refuses_bad_arguments():
    spec = columns._scan_spec(Decision, False)[1]
    assert columns._scan.scan([[]], 0, *spec) is not None  # no messages: empty columns
    with pytest.raises(ValueError, match="do not hold"):
        columns._scan.scan([[b"{}"]], 2, *spec)
    with pytest.raises(TypeError, match="not bytes"):
        columns._scan.scan([["{}"]], 1, *spec)
    with pytest.raises(ValueError, match="outside its buffers"):
        columns._scan.scan([(bytes([40] + [0] * 15), ())], 1, *spec)
    with pytest.raises(ValueError, match="unknown kind"):
        columns._scan.scan([[]], 0, b"z", b"", b"\0\0\0\0")


# ----- the cache of tables --------------------------------------------------------------------------------------
@pytest.fixture
def dataset(world, tmp_path):
    """A dataset folder of two small runs, and the tables built from its archives directly."""
    d = tmp_path / "runs"
    for seed in (0, 1):
        run_to_dir(RunConfig(algorithm="sagg-riac", movements=120, eval_every=60), seed, d, world=world)
    folder = build([d], name="cached", version="1", out=tmp_path / "ds")
    return folder, T.tables([R.read_archive(p) for p in sorted(d.glob("*/events.mcap"))])


def _no_build(monkeypatch):
    monkeypatch.setattr(dsformat, "tables", lambda *a, **k: pytest.fail("the tables were built, not read"))


def test_a_second_load_reads_the_cached_tables(dataset, monkeypatch):
    folder, want = dataset
    first = load(folder)
    same_tables(first.tables(), want)
    assert sorted(p.name for p in first.cache_dir().iterdir()) == sorted(
        [dsformat.CACHE_MANIFEST, *(f"{n}.parquet" for n in T.TABLE_NAMES)]
    )
    _no_build(monkeypatch)
    same_tables(load(folder).tables(), want)
    lazy = load(folder).tables(lazy=True)
    assert all(isinstance(lf, pl.LazyFrame) for lf in lazy.values())
    same_tables({n: lf.collect() for n, lf in lazy.items()}, want)
    assert isinstance(load(folder).table("movements", lazy=True), pl.LazyFrame)
    assert not list((folder).glob("*.parquet"))  # nothing written in the dataset's folder


def test_without_the_cache_nothing_is_written(dataset):
    folder, want = dataset
    ds = load(folder, cache=False)
    same_tables(ds.tables(), want)
    assert isinstance(ds.table("runs", lazy=True), pl.LazyFrame) and not ds.cache_dir().exists()


def test_another_archive_or_table_version_misses_the_cache(dataset, world, tmp_path, monkeypatch):
    folder, want = dataset
    ds = load(folder)
    ds.tables()
    key = ds.cache_key()
    d = tmp_path / "other"
    run_to_dir(RunConfig(algorithm="sagg-riac", movements=120, eval_every=60), 0, d, world=world)
    run_to_dir(RunConfig(algorithm="sagg-riac", movements=60, eval_every=60), 1, d, world=world)  # another archive
    other = load(build([d], name="cached", version="1", out=tmp_path / "ds2"))
    assert other.cache_key() != key
    assert other.table("runs")["movements"].to_list() == [120, 60]
    monkeypatch.setattr(T, "TABLE_VERSION", T.TABLE_VERSION + 1)
    again = load(folder)
    assert again.cache_key() != key and not again.cache_dir().exists()
    built = []
    real = dsformat.tables
    monkeypatch.setattr(dsformat, "tables", lambda *a, **k: built.append(1) or real(*a, **k))
    same_tables(again.tables(), want)
    assert built == [1]


@pytest.mark.parametrize(
    "damage",
    [
        lambda d: (d / "movements.parquet").write_bytes((d / "movements.parquet").read_bytes()[:100]),  # truncated
        lambda d: (d / "runs.parquet").write_bytes(random.Random(0).randbytes((d / "runs.parquet").stat().st_size)),
        lambda d: (d / "interest.parquet").unlink(),
        lambda d: (d / dsformat.CACHE_MANIFEST).write_bytes(b"{not json"),
        lambda d: (d / dsformat.CACHE_MANIFEST).unlink(),
    ],
    ids=["truncated", "garbage", "missing file", "garbage manifest", "no manifest"],
)
@pytest.mark.parametrize("lazy", [False, True])
def test_a_damaged_cache_is_rebuilt_with_a_warning(dataset, damage, lazy):
    folder, want = dataset
    load(folder).tables()
    damage(load(folder).cache_dir())
    with pytest.warns(TableCacheWarning, match="damaged.*rebuilding them from the archives"):
        got = load(folder).tables(lazy=lazy)
    same_tables({n: t.collect() if lazy else t for n, t in got.items()}, want)
    same_tables(load(folder).tables(), want)  # repaired: no warning now (warnings are errors in the tests)


def test_a_cached_file_of_another_schema_is_rebuilt(dataset):
    folder, want = dataset
    ds = load(folder)
    ds.tables()
    d = ds.cache_dir()
    pl.DataFrame({"x": [1]}).write_parquet(d / "splits.parquet")
    manifest = (d / dsformat.CACHE_MANIFEST).read_text()
    import json

    m = json.loads(manifest)
    m["files"]["splits"] = {
        "sha256": dsformat.sha256_file(d / "splits.parquet"),
        "bytes": (d / "splits.parquet").stat().st_size,
    }
    (d / dsformat.CACHE_MANIFEST).write_text(json.dumps(m))
    with pytest.warns(TableCacheWarning, match="schema"):
        same_tables(load(folder).tables(), want)


def test_a_cache_that_cannot_be_written_warns_and_the_tables_come_from_memory(dataset, monkeypatch):
    folder, want = dataset

    def refuse(dest):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(dsformat, "atomic_folder", refuse)
    ds = load(folder)
    with pytest.warns(TableCacheWarning, match="could not be cached"):
        got = ds.tables()
    same_tables(got, want)
    assert isinstance(ds.table("movements", lazy=True), pl.LazyFrame)


# ----- schema version 3: packed float vectors -------------------------------------------------------------------
def _packed_movement(i: int, policy: tuple[float, ...], value: tuple[float, ...] = (0.5, -1.0)) -> bytes:
    from sgim_repro.config import canonical_json
    from sgim_repro.events import message_fields

    e = Movement(index=i, episode=i // 10, policy=policy, kind="throw", value=value)
    return canonical_json(message_fields(e, 3)).encode()


def test_packed_vectors_decode_in_bulk_as_the_general_decoder_and_the_archive_do(scan):
    """Mixed lengths (two envs in one batch), the empty vector, -0.0 and extremes: the canonical decoder, the
    general one and the per-message path give the same column."""
    vecs = [(0.1, -0.0, 5e-324), (), (1.7976931348623157e308,), (0.25, 0.5, -3.0), (7.0,) * 12]
    msgs = [_packed_movement(i, v, v[:2]) for i, v in enumerate(vecs)]
    fast = columns.decode_canonical(msgs, Movement, packed=True)
    general = columns.checked_ndjson(msgs, Movement, Path("x"), packed=True)
    assert fast is not None and fast.equals(general)
    assert fast["policy"].to_list() == [list(v) for v in vecs]
    assert fast["value"].to_list() == [list(v[:2]) for v in vecs]
    assert fast["policy"].list.get(0, null_on_oob=True).to_list()[0] == 0.1
    assert columns.decode_canonical(msgs, Movement) is None  # read as unpacked, they are not canonical


@pytest.mark.parametrize(
    ("edit", "why"),
    [
        (lambda m: m.replace(b'"policy":"', b'"policy":"!'), "policy is not a packed float64 vector"),
        (lambda m: m.replace(b'"policy":"', b'"policy":"AAAA'), "policy is not a packed float64 vector"),
        (lambda m: m.replace(b'"policy":"AAAAAAAA8D8="', b'"policy":[1.0]'), "policy is not a string"),
        (lambda m: m.replace(b'"value":"AAAAAAAA8D8="', b'"value":"AAAAAAAA8H8="'), "value is not a packed"),  # +inf
        (lambda m: m.replace(b'"value":"AAAAAAAA8D8="', b'"value":"AAAAAAAA8D9="'), "value is not a packed"),  # bits
        (lambda m: m.replace(b',"value":"AAAAAAAA8D8="', b""), "value missing or null"),
    ],
)
def test_a_damaged_packed_vector_is_named(edit, why, scan):
    good = [_packed_movement(i, (1.0,), (1.0,)) for i in range(4)]
    bad = [*good[:2], edit(good[2]), good[3]]
    assert bad[2] != good[2]
    assert columns.decode_canonical(bad, Movement, packed=True) is None
    with pytest.raises(R.ArchiveError, match=f"x: its movement messages do not match their schema: {why}"):
        columns.decode(bad, Movement, Path("x"), packed=True)


def test_the_archive_names_a_damaged_packed_vector():
    obj = {"index": 0, "episode": 0, "kind": "throw", "policy": "AAAA", "value": [1.0]}
    assert (
        R._unpack("movement", dict(obj))
        == "policy = 'AAAA' is not a packed float64 vector (3 bytes, not a whole number of float64s (8 bytes each))"
    )
    assert "value = [1.0] is not a string" in R._unpack("movement", {**obj, "policy": "AAAAAAAA8D8="})
    ok = {**obj, "policy": "AAAAAAAA8D8=", "value": ""}
    assert R._unpack("movement", ok) is None and ok["policy"] == [1.0] and ok["value"] == []
