"""What would a record whose movements are batched (one message per flushed chunk, columns inside) cost and give?

Issue 27's three targets (quick's tables cold <= 0.5x the walk, a million movements into a table <= 1 s, the
archive and its tables <= 2 MB per 10,000 movements) are not met together by record schema 4: its columnar
copy repeats the movements' vectors (0.92 MB per 10k of its 1.07) beside the messages that also hold them.
This script measures the candidate the note names, without changing the record: the same archives re-written
with every run of ``batch`` consecutive movement messages replaced by ONE message holding them as columns
(``index`` of the first, ``episode`` and ``kind`` as lists, ``policy`` and ``value`` as one byte-planed base64
matrix each, as schema 3 packs one vector), and the columnar copy without its movements table (the batches are
already columns). It prints the sizes per 10,000 movements of schema 4 as written and of the batched variant,
and the time to turn a million batched movements into a polars table (mcap's reader, msgspec, numpy) beside
``tables([path])`` of schema 4 on the same movements, in the same command. It also walks both records with mcap's
stream reader (bench_tables' baseline) and prints what the batched record's eight tables would cost against its
own walk: its seven other tables from the copy (timed on the schema-4 copies, which hold the same seven) plus its
movements from the batches. Batching makes the walk itself about four times cheaper (a quarter of the messages),
so the batched record's tables cost about twice its walk: the first target (0.5x) and the third (2 MB) are not
met by one record, measured here in one command.

    python benchmarks/bench_batched_movements.py [--dataset quick] [--batch 1000] [--repeat 3]

Nothing here is the record: a measurement to decide a schema 5, not a format.
"""

from __future__ import annotations

import argparse
import base64
import statistics
import tempfile
import time
from pathlib import Path

import msgspec
import numpy as np
import polars as pl
from bench_tables import walk
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from sgim_repro.archive.tables import TABLE_NAMES, tables
from sgim_repro.datasets.format import load

MOVEMENT_TABLE = "tables/movements.parquet"


def planes(m: np.ndarray) -> str:
    """A float64 matrix (rows x cols) as base64 of its bytes split into 8 planes (the exponent bytes together)."""
    raw = np.ascontiguousarray(m, "<f8").view(np.uint8).reshape(-1, 8)
    return base64.b64encode(raw.T.tobytes()).decode("ascii")


def unplanes(text: str, cols: int) -> np.ndarray:
    b = np.frombuffer(base64.b64decode(text), np.uint8)
    return b.reshape(8, -1).T.copy().view("<f8").reshape(-1, cols)


class Batch(msgspec.Struct):
    index: int
    episode: list[int]
    kind: list[str]
    policy: str
    value: str
    dims: tuple[int, int]


def rewrite(src: Path, dst: Path, batch: int, by_episode: bool) -> None:
    """``src`` with its movement messages batched and its movement table dropped from the copy: ``batch``
    consecutive movements per message, or (``by_episode``) also cut wherever another event comes between two
    movements (one episode's movements, in the record's own order)."""
    reader = make_reader(src.open("rb"))
    summary = reader.get_summary()
    with dst.open("wb") as f:
        w = Writer(f, chunk_size=1 << 20, compression=CompressionType.ZSTD, enable_data_crcs=True)
        w.start(profile="sgim-repro", library="bench")
        schema_ids, channel_ids = {}, {}
        for sid, s in summary.schemas.items():
            schema_ids[sid] = w.register_schema(s.name, s.encoding, s.data)
        for cid, c in summary.channels.items():
            channel_ids[cid] = w.register_channel(c.topic, c.message_encoding, schema_ids.get(c.schema_id, 0))
        pending: list[dict] = []
        move_channel = None

        def flush(t: int) -> None:
            if not pending:
                return
            pol = np.array([unplanes(p["policy"], 1)[:, 0] for p in pending])
            val = np.array([unplanes(p["value"], 1)[:, 0] for p in pending])
            msg = Batch(
                index=pending[0]["index"],
                episode=[p["episode"] for p in pending],
                kind=[p["kind"] for p in pending],
                policy=planes(pol),
                value=planes(val),
                dims=(pol.shape[1], val.shape[1]),
            )
            w.add_message(move_channel, t, msgspec.json.encode(msg), t)
            pending.clear()

        for _schema, channel, message in reader.iter_messages(log_time_order=False):
            if channel.topic == "movement":
                move_channel = channel_ids[channel.id]
                pending.append(msgspec.json.decode(message.data))
                if len(pending) == batch:
                    flush(message.log_time)
                continue
            if pending and by_episode:
                flush(message.log_time)
            w.add_message(channel_ids[channel.id], message.log_time, message.data, message.publish_time)
        flush(0)
        for att in reader.iter_attachments():
            if att.name != MOVEMENT_TABLE:
                w.add_attachment(att.create_time, att.log_time, att.name, att.media_type, att.data)
        for md in reader.iter_metadata():
            w.add_metadata(md.name, md.metadata)
        w.finish()


def batched_table(path: Path) -> pl.DataFrame:
    """The movements table of a batched file: its batch messages decoded and stacked."""
    dec = msgspec.json.Decoder(Batch)
    idx, ep, kind, pol, val = [], [], [], [], []
    with path.open("rb") as f:
        for _s, _c, m in make_reader(f).iter_messages(topics=["movement"], log_time_order=False):
            b = dec.decode(m.data)
            n = len(b.episode)
            idx.append(np.arange(b.index, b.index + n))
            ep.append(b.episode)
            kind.extend(b.kind)
            pol.append(unplanes(b.policy, b.dims[0]))
            val.append(unplanes(b.value, b.dims[1]))
    p, v = np.concatenate(pol), np.concatenate(val)
    return pl.DataFrame(
        {
            "index": np.concatenate(idx),
            "episode": np.concatenate([np.asarray(e) for e in ep]),
            "kind": kind,
            "policy": pl.Series(p).cast(pl.List(pl.Float64)),
            "value": pl.Series(v).cast(pl.List(pl.Float64)),
        }
    )


def timed(f) -> float:
    t0 = time.perf_counter()
    f()
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--dataset", default="quick")
    ap.add_argument("--batch", type=int, default=1000, help="movements per batch at most")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument(
        "--million", type=Path, default=None, help="a schema-4 archive of many movements (bench_tables writes one)"
    )
    args = ap.parse_args()
    ds = load(args.dataset, cache=False)
    paths = [ds.path / r["run"] / "events.mcap" for r in ds.index["runs"]]
    moves = int(ds.table("runs")["movements"].sum())
    tmp = Path(tempfile.mkdtemp(prefix="sgim-batched-"))
    per = 1e4 / moves / 1e6
    t4 = tables(paths)["movements"].select("index", "episode", "kind", "policy", "value")
    print(f"{ds.name}: {len(paths)} runs, {moves} movements")
    print(f"  archive per 10,000 movements: schema 4 as written {sum(p.stat().st_size for p in paths) * per:.2f} MB")
    others = [n for n in TABLE_NAMES if n != "movements"]
    for mode in ("episode", "count"):
        out = [tmp / f"{mode}-{i}.mcap" for i in range(len(paths))]
        for p, q in zip(paths, out, strict=True):
            rewrite(p, q, args.batch, by_episode=mode == "episode")
        n_msgs = sum(
            v
            for q in out
            for s in [make_reader(q.open("rb")).get_summary()]
            for k, v in s.statistics.channel_message_counts.items()
            if s.channels[k].topic == "movement"
        )
        tb = pl.concat([batched_table(q) for q in out])
        same = t4.equals(tb.with_columns(pl.col(c).cast(t4[c].dtype) for c in ("index", "episode")))
        r4, rb, ro, w4, wb = [], [], [], [], []
        for _ in range(args.repeat):
            r4.append(timed(lambda: tables(paths)))
            rb.append(timed(lambda out=out: [batched_table(q) for q in out]))
            ro.append(timed(lambda: tables(paths, only=others)))
            w4.append(timed(lambda: walk(paths)))
            wb.append(timed(lambda out=out: walk(out)))
        m = statistics.median
        eight = [b + o for b, o in zip(rb, ro, strict=True)]
        print(
            f"  batched by {mode} (at most {args.batch}): {sum(q.stat().st_size for q in out) * per:.2f} MB per 10k, "
            f"{moves / n_msgs:.1f} movements per message; the same movements table: {same}; its movements table "
            f"{m(rb):.2f} s (mcap's reader) vs schema 4's eight tables {m(r4):.2f} s\n"
            f"    walk with mcap's stream reader: schema 4 {m(w4):.2f} s, batched {m(wb):.2f} s; eight tables: "
            f"schema 4 {m(r4) / m(w4):.2f}x its walk, batched {m(eight):.2f} s = {m(eight) / m(wb):.2f}x its walk "
            f"({m(eight) / m(w4):.2f}x schema 4's)"
        )
    if args.million and args.million.exists():
        big = tmp / "million.mcap"
        rewrite(args.million, big, args.batch, by_episode=False)
        n = tables([args.million])["movements"].height
        m4 = statistics.median(timed(lambda: tables([args.million])) for _ in range(args.repeat))
        mb = statistics.median(timed(lambda: batched_table(big)) for _ in range(args.repeat))
        print(
            f"{n} movements (synthetic, batched by count): schema 4 tables([path]) {m4:.2f} s, batched movements "
            f"into a table {mb:.2f} s ({mb / m4:.2f}x); per 10k {args.million.stat().st_size / n * 1e4 / 1e6:.2f} MB "
            f"vs {big.stat().st_size / n * 1e4 / 1e6:.2f} MB"
        )


if __name__ == "__main__":
    main()
