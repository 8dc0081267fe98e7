"""The reader's fast walk, the tables from the columnar copy and from the messages, and the tables' Parquet cache.

* The fast walk reads what mcap's stream reader reads: the same archive or the same error, on whole files and
  on files cut, flipped and appended to at random offsets.
* The tables equal a reference built here with the standard library's ``json`` (a decoder that is not the
  reader's) over archives of every schema version: a tabletop sgim-acts run, a reach run, a truncated archive, a
  sweep (two runs with the same algorithm and seed), part of the shipped quick dataset (schema 1); schema 4's
  come from its columnar copy, the others' from their messages.
* A message that does not decode, or a damaged packed vector, is named with its archive.
* A dataset's second load reads its cached tables; another archive or another table-code version misses the
  cache; a truncated or garbage cached file is rebuilt with a warning, never an error.
"""

from __future__ import annotations

import json
import random
from pathlib import Path

import polars as pl
import pytest
from mcap.reader import make_reader

from sgim_repro.archive import reader as R
from sgim_repro.archive import tables as T
from sgim_repro.archive.columnar import RUN_FIELDS, copy_of, event_schema
from sgim_repro.archive.writer import McapSink
from sgim_repro.datasets import build, load
from sgim_repro.datasets import format as dsformat
from sgim_repro.datasets.format import TableCacheWarning
from sgim_repro.events import RENAMED, Movement, unpack_vector, vector_fields
from sgim_repro.experiment import RunConfig, load_world, run
from sgim_repro.run_dirs import run_to_dir


# ----- a reference reader and table builder ---------------------------------------------------------------------
def reference_read(blob: bytes, p: Path) -> R.Archive:
    """read_archive_bytes with mcap's stream reader walking every record."""
    if blob[: len(R.MAGIC)] != R.MAGIC:
        return R.read_archive_bytes(blob, p)  # decided before any walk
    return R._finish(blob, p, R._reference_walk(blob, p))


def _plain(arc: R.Archive, topic: str) -> list[dict]:
    """The messages of ``topic`` with the standard library's json, under schema 4's names, vectors unpacked."""
    out = []
    for raw in arc.raw.get(topic, []):
        obj = json.loads(raw)
        for new, old in RENAMED.get(topic, {}).items():
            if old in obj:
                obj[new] = obj.pop(old)
        for name in vector_fields(R.TOPICS[topic]):
            if isinstance(obj[name], str):
                obj[name] = unpack_vector(obj[name])
        out.append(obj)
    return out


def reference_tables(archives):
    """The eight tables, row by row from json-decoded messages."""
    sch = T.schemas()
    parts = {n: [] for n in T.TABLE_NAMES}
    archives = list(archives)
    for arc, rid in zip(archives, T.run_ids(archives), strict=True):
        st = arc.started()
        key = {"run": rid, "algorithm": st.algorithm if st else None, "seed": st.seed if st else None}
        for name, cls in T.EVENT_TABLES.items():
            rows = [{**key, **{k: m[k] for k in event_schema(cls)}} for m in _plain(arc, cls.TOPIC)]
            parts[name].append(pl.DataFrame(rows, schema=sch[name]))
        rows = []
        for e in _plain(arc, "evaluation"):
            for kind, err in sorted(e["errors"].items()):
                rows.append(
                    {**key, "movement": e["movements_after"], "episode": e["episode"], "kind": kind, "error": err}
                )
            rows.append(
                {
                    **key,
                    "movement": e["movements_after"],
                    "episode": e["episode"],
                    "kind": "mean",
                    "error": e["mean_error"],
                }
            )
        parts["evaluations"].append(pl.DataFrame(rows, schema=sch["evaluations"]))
        fin = (_plain(arc, "run_finished") or [None])[0]
        parts["runs"].append(
            pl.DataFrame(
                [
                    {
                        "run": rid,
                        **{k: getattr(st, k) if st else None for k in RUN_FIELDS},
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
    assert (a.path, a.metadata, a.complete, a.problem, a.n_events, a.attachments) == (
        b.path,
        b.metadata,
        b.complete,
        b.problem,
        b.n_events,
        b.attachments,
    )
    assert a.raw == b.raw and a._order == b._order and a.counts() == b.counts()


def same_tables(got: dict, want: dict) -> None:
    assert list(got) == list(T.TABLE_NAMES)
    for name in T.TABLE_NAMES:
        assert got[name].schema == want[name].schema, name
        assert got[name].equals(want[name]), name


def as_version(path: Path, version: int, root: Path) -> Path:
    """The archive's events re-written in schema ``version`` to ``root/<its folder>/events.mcap``."""
    out = root / path.parent.name / "events.mcap"
    out.parent.mkdir(parents=True)
    sink = McapSink(out, flush_every=50, schema_version=version)
    for e in R.read_archive(path).events():
        sink.emit(e)
    sink.close()
    return out


# ----- fixtures -------------------------------------------------------------------------------------------------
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
    with open(runs["sgim-acts"], "rb") as f:  # the columnar copy's attachments follow the chunks
        data = min(i.offset for i in make_reader(f).get_summary().attachment_indexes)
    arc = R.read_archive_bytes(blob[: data // 2], runs["sgim-acts"])  # cut inside a chunk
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


# ----- tables: the same as the reference's --------------------------------------------------------------------
@pytest.mark.parametrize("version", [1, 2, 3, 4])
def test_tables_equal_the_reference_on_tabletop_reach_cut_and_sweep_archives(runs, tmp_path, version):
    paths = [runs["sgim-acts"], runs["reach"], None, runs["sweep-a"], runs["sweep-b"]]
    paths = [as_version(p, version, tmp_path / f"v{version}") if p else None for p in paths]
    blob = paths[0].read_bytes()
    cut = tmp_path / "cut" / "events.mcap"
    cut.parent.mkdir()
    cut.write_bytes(blob[: int(len(blob) * 0.6)])
    paths[2] = cut
    arcs = [R.read_archive(p) for p in paths]
    new = version >= 4  # a columnar copy in every archive but the cut one (cut before its copy is whole)
    assert [copy_of(a) is not None for a in arcs] == [new, new, False, new, new]
    want = reference_tables([reference_read(p.read_bytes(), p) for p in paths])
    same_tables(T.tables(arcs), want)
    same_tables(T.tables(paths), want)
    got = T.tables(arcs)
    assert got["runs"]["complete"].to_list() == [True, True, False, True, True]
    assert got["runs"]["run"].n_unique() == 4  # the sweep pair named apart by config hash (the cut run twice)
    for p in paths:  # one at a time too
        same_tables(T.tables([p]), reference_tables([reference_read(p.read_bytes(), p)]))


def test_tables_equal_the_reference_on_the_shipped_quick_dataset():
    ds = load("quick", cache=False)
    arcs = ds.archives()[::8]  # nine runs, one per algorithm
    same_tables(T.tables(arcs), reference_tables([reference_read(a.path.read_bytes(), a.path) for a in arcs]))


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


def test_an_unknown_table_is_a_clear_error(runs):
    with pytest.raises(ValueError, match=r"unknown table.*expected runs, decisions"):
        T.tables([runs["reach"]], only=["moves"])


def handmade(out: Path, src: R.Archive, messages, version: int = 3, **writer) -> Path:
    """An archive written by mcap's own Writer with sgim-repro's channels and schemas of ``version`` and
    ``src``'s metadata: ``messages`` ``(sequence, topic, data)`` in the order given (``writer``: the Writer's
    options)."""
    from mcap.writer import CompressionType, Writer

    from sgim_repro.config import canonical_json
    from sgim_repro.events import CORE_TYPES, json_schema

    out.parent.mkdir()
    with open(out, "wb") as f:
        w = Writer(f, compression=CompressionType.ZSTD, **writer)
        w.start(profile="sgim-repro", library="test")
        ch = {}
        for cls in CORE_TYPES:
            sch = json_schema(cls, version)
            ch[cls.TOPIC] = w.register_channel(
                cls.TOPIC, "json", w.register_schema(sch["title"], "jsonschema", canonical_json(sch).encode())
            )
        for name, meta in src.metadata.items():
            w.add_metadata(name, meta)
        for seq, topic, data in messages:
            w.add_message(ch[topic], log_time=seq, publish_time=seq, data=data, sequence=seq)
        w.finish()
    return out


def undecodable(path: Path, out: Path) -> Path:
    """``path``'s archive written again by :func:`handmade` with its eighth movement's policy a string."""
    src = R.read_archive(path)
    messages = []
    for seq, (_, topic, i) in enumerate(src._order):
        data = src.raw[topic][i]
        if topic == "movement" and i == 7:
            data = data.replace(b'"policy":', b'"policy":"x","y":')
        messages.append((seq, topic, data))
    return handmade(out, src, messages, chunk_size=4096)


def test_a_message_that_does_not_decode_is_named(runs, tmp_path):
    out = undecodable(as_version(runs["reach"], 3, tmp_path / "v3"), tmp_path / "bad" / "events.mcap")
    with pytest.raises(R.ArchiveError, match=rf"{out}: movement message 7 does not match the movement schema") as a:
        T.tables([R.read_archive(out)])
    with pytest.raises(R.ArchiveError) as b:
        T.tables([out])
    assert str(a.value) == str(b.value)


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


# ----- schema version 3 on: packed float vectors ---------------------------------------------------------------
def _packed_movement(i: int, policy: tuple[float, ...], value: tuple[float, ...] = (0.5, -1.0)) -> bytes:
    from sgim_repro.config import canonical_json
    from sgim_repro.events import message_fields

    e = Movement(index=i, episode=i // 10, policy=policy, kind="throw", value=value)
    return canonical_json(message_fields(e, 3)).encode()


@pytest.mark.parametrize(
    ("edit", "why"),
    [
        (lambda m: m.replace(b'"policy":"', b'"policy":"!'), "policy is not a packed float64 vector .not base64"),
        (lambda m: m.replace(b'"policy":"', b'"policy":"AAAA'), "policy is not a packed float64 vector .11 bytes"),
        (
            lambda m: m.replace(b'"policy":"AAAAAAAA8D8="', b'"policy":[1.0]'),
            "Expected `str`, got `array` - at `..policy`",
        ),
        (
            lambda m: m.replace(b'"value":"AAAAAAAA8D8="', b'"value":"AAAAAAAA8H8="'),
            "value is not a packed.*not finite",
        ),
        (lambda m: m.replace(b'"value":"AAAAAAAA8D8="', b'"value":"AAAAAAAA8D9="'), "value is not a packed.*canonical"),
        (lambda m: m.replace(b',"value":"AAAAAAAA8D8="', b""), "missing required field `value`"),
        (lambda m: m.replace(b'"index":2', b'"index":2.5'), "Expected `int`, got `float` - at `..index`"),
        (lambda m: m.replace(b'"index":2', b'"index":2,"extra":1'), "unknown field `extra`"),
    ],
)
def test_a_damaged_message_is_named(edit, why):
    """Each way a message may not match its schema, said by the decoder (msgspec's words, or the vector's)."""
    from sgim_repro.events import MessageError, decoder

    good = _packed_movement(2, (1.0,), (1.0,))
    bad = edit(good)
    assert bad != good
    assert decoder("movement", 3)(good) == Movement(index=2, episode=0, policy=(1.0,), kind="throw", value=(1.0,))
    with pytest.raises(MessageError, match=why):
        decoder("movement", 3)(bad)


# ----- a whole schema-4 archive's tables from its summary and copy alone ----------------------------------------
def test_a_whole_archive_s_tables_come_from_its_summary_and_copy(runs, tmp_path, monkeypatch):
    """No chunk but the first and last is decompressed (the start and end events), no message decoded: the
    same tables as from every record."""
    paths = [runs["sgim-acts"], runs["reach"]]
    want = T.tables([R.read_archive(p) for p in paths])
    monkeypatch.setattr(T, "read_archive", lambda p: pytest.fail(f"{p} read record by record"))
    same_tables(T.tables(paths), want)
    arc = R.read_archive_summary(paths[0])
    assert arc.complete and arc.counts() == R.read_archive(paths[0]).counts() and not arc.raw


def test_the_summary_path_vouches_only_for_whole_archives(runs, tmp_path):
    """Cut, flipped or appended to anywhere: read_archive_summary says None, and the tables of the path and of
    read_archive agree (tables or error); a whole schema-3 archive has no copy: read record by record."""
    blob = runs["sgim-acts"].read_bytes()
    p = tmp_path / "x" / "events.mcap"
    p.parent.mkdir()
    rng = random.Random(27)
    cases = [blob + b"junk", blob + blob, blob[:-1], blob[: len(blob) // 2]]
    for _ in range(120):
        b = bytearray(blob)
        b[rng.randrange(len(blob))] ^= rng.randrange(1, 256)
        cases.append(bytes(b))
    taken = 0
    for case in cases:
        p.write_bytes(case)
        fast = R.read_archive_summary(p)
        try:
            want = T.tables([R.read_archive(p)])
        except R.ArchiveError as exc:
            assert fast is None or case == blob
            with pytest.raises(R.ArchiveError) as got:
                T.tables([p])
            assert str(got.value) == str(exc)
            continue
        if fast is not None:
            taken += 1
            assert fast.complete and fast.counts() == R.read_archive(p).counts()
        same_tables(T.tables([p]), want)
    v3 = as_version(runs["sgim-acts"], 3, tmp_path / "v3")
    assert copy_of(R.read_archive_summary(v3)) is None  # whole, but no copy: read record by record
    assert taken == 0  # every byte is under a CRC, the magic or the footer's checks: no damaged file is taken


@pytest.mark.parametrize("version", [1, 3])
def test_messages_decode_in_bulk_as_one_by_one(runs, tmp_path, version):
    """The bulk decoder (one msgspec call, vectors unpacked by numpy) gives the per-message decoder's frame,
    and hands over (None) where a message does not match, for the per-message decoder to name it."""
    from sgim_repro.archive.columnar import frame, messages_frame

    arc = R.read_archive(as_version(runs["sgim-acts"], version, tmp_path / f"v{version}"))
    for cls in T.EVENT_TABLES.values():
        raws = arc.message_bytes(cls.TOPIC)
        assert messages_frame(cls, raws, version).equals(frame(cls, arc.decoded(cls.TOPIC))), cls.TOPIC
    vecs = [(0.1, -0.0, 5e-324), (), (7.0,) * 12, (1.0,)]
    mixed = messages_frame(Movement, [_packed_movement(i, v, v[:1]) for i, v in enumerate(vecs)], 3)
    assert mixed["policy"].to_list() == [list(v) for v in vecs] and mixed["value"].to_list() == [
        list(v[:1]) for v in vecs
    ]
    good = [_packed_movement(i, (1.0,), (1.0,)) for i in range(4)]
    for edit in (
        lambda m: m.replace(b'"policy":"', b'"policy":"!'),  # not base64
        lambda m: m.replace(b'"policy":"', b'"policy":"AAAA'),  # not whole float64s
        lambda m: m.replace(b'"value":"AAAAAAAA8D8="', b'"value":"AAAAAAAA8H8="'),  # +inf
        lambda m: m.replace(b'"value":"AAAAAAAA8D8="', b'"value":"AAAAAAAA8D9="'),  # padding bits
        lambda m: m.replace(b'"index":2', b'"index":2.5'),
    ):
        bad = [*good[:2], edit(good[2]), good[3]]
        assert bad[2] != good[2] and messages_frame(Movement, bad, 3) is None


# ----- the copies of many archives read together -------------------------------------------------------------------
def test_copies_read_together_are_each_archive_s_copy(runs, monkeypatch):
    """copies_of gives, archive by archive, what copy_of gives (None for a schema-3 archive among them), and the
    tables of a group are those of its archives read one by one: also across a group boundary."""
    from sgim_repro.archive.columnar import copies_of

    paths = [runs["sgim-acts"], runs["reach"], runs["sweep-a"], runs["sweep-b"]]
    arcs = [R.read_archive(p) for p in paths]
    v3 = R.read_archive(as_version(runs["reach"], 3, runs["sgim-acts"].parent.parent / "v3-together"))
    got = copies_of([*arcs, v3])
    assert got[-1] is None and copy_of(v3) is None
    for arc, copy in zip(arcs, got, strict=False):
        want = copy_of(arc)
        assert list(copy) == list(want)
        for name in want:
            assert copy[name].equals(want[name]), name
    alone = [T.tables([a]) for a in [*arcs, v3]]
    for group in (2, 64):
        monkeypatch.setattr(T, "GROUP", group)
        together = T.tables([*paths, v3])
        for name in T.TABLE_NAMES:
            assert together[name].drop("run").equals(pl.concat([t[name] for t in alone]).drop("run")), name


def test_one_damaged_copy_among_many_is_named_as_if_read_alone(runs):
    """A copy with another column type, or one row short, among good ones: the group is read archive by archive
    and the error names that archive's file, as tables([it]) alone would; an earlier damaged copy is named before
    a later file that cannot be read."""
    from sgim_repro.archive.columnar import copies_of, frame, to_parquet

    paths = [runs["sgim-acts"], runs["reach"], runs["sweep-a"]]
    for label, damage in {
        "type": lambda df: df.with_columns(pl.col("episode").cast(pl.Int32)),
        "short": lambda df: df.head(df.height - 1),
    }.items():
        arcs = [R.read_archive(p) for p in paths]
        bad = arcs[1]
        moves = frame(Movement, bad.decoded("movement"))
        bad.attachments = {**bad.attachments, "tables/movements.parquet": to_parquet(damage(moves))}
        assert copies_of(arcs) == [None, None, None], label
        with pytest.raises(R.ArchiveError) as alone:
            T.tables([bad])
        with pytest.raises(R.ArchiveError) as together:
            T.tables(arcs)
        assert str(together.value) == str(alone.value) and str(bad.path) in str(together.value), label

        def then_unreadable(arcs=arcs):
            yield from arcs
            raise R.ArchiveError("/nowhere/events.mcap: not an MCAP archive")

        with pytest.raises(R.ArchiveError) as first:
            T.tables(then_unreadable())
        assert str(first.value) == str(alone.value), label
