"""What a future record version could gain (issue 14, item 3): archive size per encoding lever, and the
cost of decoding a policy column from its JSON text against base64 float64.

1. Size: one real run (``--movements``, default 10,000; ``--algorithm`` sgim-acts, seed 0) is archived as
   the writer does today and re-written in schema 2 (vectors as JSON numbers), whose messages are then
   re-encoded under one lever at a time: the schema-1 clock, zstd levels,
   chunk sizes, no message indexes, the movement topic's ``policy``/``value`` as base64 float64, and every
   float vector of every topic as base64 float64, its bytes as written or in byte planes (record version 3).
   mcap-python compresses every chunk with ``zstandard.compress`` at level 3; the levels are measured by
   swapping that module attribute for this script's writer only (never done in sgim-repro itself).
2. Decode: ``--decode`` policies of 10 random floats from their canonical JSON text (polars split and
   cast, what the tables' regex decoder did before record schema 4) against base64 float64 (polars
   ``str.decode("base64")`` and Python's ``b64decode``), each checked to round-trip exactly.

    python -P benchmarks/bench_encodings.py [--movements 10000] [--decode 1000000]
"""

from __future__ import annotations

import argparse
import base64
import io
import json
import sys
import tempfile
import time
import types
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))  # the benchmarks' shared helpers (also under -P)
from shared import rewritten


def _messages(path: Path) -> list[tuple]:
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        return [(ch.topic, sch.name, sch.data, m) for sch, ch, m in make_reader(f).iter_messages(log_time_order=False)]


def _b64(data: bytes, topic: str, how: str) -> bytes:
    """A message with float vectors as base64 float64: ``movement`` (its policy and value only), ``all`` (every
    vector of every topic) or ``shuffled`` (every vector, its bytes in planes: every element's first byte,
    then every element's second byte, ...)."""
    obj = json.loads(data)
    keys = ("policy", "value") if how == "movement" else [k for k, v in obj.items() if _vector(v)]
    if how == "movement" and topic != "movement":
        return data
    for k in keys:
        raw = np.asarray(obj[k], dtype="<f8").view(np.uint8).reshape(-1, 8)
        obj[k] = base64.b64encode((raw.T if how == "shuffled" else raw).tobytes()).decode()
    return json.dumps(obj, sort_keys=True, separators=(",", ":")).encode()


def _vector(v) -> bool:
    return isinstance(v, list) and bool(v) and all(type(x) in (int, float) for x in v)


def encoded_size(msgs, *, level=3, flush=1000, chunk=1 << 20, message_index=True, clock=1, b64="") -> tuple:
    """Bytes of the archive re-encoded with one lever changed, and the CPU seconds the writing took."""
    import mcap.writer as mw
    import zstandard

    kept = mw.zstandard
    mw.zstandard = types.SimpleNamespace(compress=zstandard.ZstdCompressor(level=level).compress)
    try:
        buf = io.BytesIO()
        index = mw.IndexType.ALL if message_index else mw.IndexType.CHUNK
        w = mw.Writer(buf, chunk_size=chunk, compression=mw.CompressionType.ZSTD, index_types=index)
        w.start("sgim-repro", "bench_encodings")
        channels: dict[str, int] = {}
        t0, n = time.process_time(), 0
        for topic, name, schema, m in msgs:
            if topic not in channels:
                channels[topic] = w.register_channel(topic, "json", w.register_schema(name, "jsonschema", schema))
            data = _b64(m.data, topic, b64) if b64 else m.data
            t = m.log_time // clock
            w.add_message(channels[topic], log_time=t, publish_time=t, data=data, sequence=m.sequence)
            if topic == "movement":
                n += 1
                if n % flush == 0:
                    w.flush()
        w.finish()
        return len(buf.getvalue()), time.process_time() - t0
    finally:
        mw.zstandard = kept


def decode_times(n: int) -> dict[str, float]:
    import polars as pl

    pol = np.random.default_rng(0).uniform(-1, 1, (n, 10))
    texts = ["[" + ",".join(map(repr, row)) + "]" for row in pol.tolist()]
    packed = [base64.b64encode(row.tobytes()).decode() for row in pol]
    out = {}
    t = time.perf_counter()
    got = pl.Series(texts).str.strip_chars("[]").str.split(",").explode().cast(pl.Float64).to_numpy()
    out["JSON text, polars split + cast"] = time.perf_counter() - t
    assert (got.reshape(n, 10) == pol).all()
    t = time.perf_counter()
    got = np.frombuffer(b"".join(pl.Series(packed).str.decode("base64").to_list()), dtype="<f8")
    out["base64 float64, polars str.decode"] = time.perf_counter() - t
    assert (got.reshape(n, 10) == pol).all()
    t = time.perf_counter()
    got = np.frombuffer(b"".join(map(base64.b64decode, packed)), dtype="<f8")
    out["base64 float64, Python b64decode"] = time.perf_counter() - t
    assert (got.reshape(n, 10) == pol).all()
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--movements", type=int, default=10_000, help="the run's budget (sizes are per 10,000)")
    ap.add_argument("--decode", type=int, default=1_000_000, help="policies decoded (0: skip)")
    ap.add_argument("--algorithm", default="sgim-acts", help="the run's algorithm")
    args = ap.parse_args()

    from sgim_repro.events import SCHEMA_VERSION
    from sgim_repro.experiment import RunConfig
    from sgim_repro.run_dirs import run_to_dir

    with tempfile.TemporaryDirectory() as tmp:
        s = run_to_dir(RunConfig(algorithm=args.algorithm, movements=args.movements), 0, Path(tmp))
        written = (s.path / "events.mcap").stat().st_size
        v2 = rewritten(s.path / "events.mcap", Path(tmp) / "v2.mcap", 2)  # the levers start from schema 2
        msgs = _messages(v2)
        written2 = v2.stat().st_size
    per10k = 10_000 / args.movements
    print(
        f"{args.algorithm} seed 0, {args.movements} movements: as written (schema {SCHEMA_VERSION}) "
        f"{written * per10k / 1e6:.3f} MB per 10k; schema 2 {written2 * per10k / 1e6:.3f}"
    )
    levers = {
        "schema 2 re-encoded (zstd 3, flush 1000, indexes)": {},
        "schema-1 clock (bare movement index)": {"clock": 1_000_000},
        "zstd level 6": {"level": 6},
        "zstd level 9": {"level": 9},
        "zstd level 19": {"level": 19},
        "flush every 2000 movements": {"flush": 2000},
        "one flush, 4 MiB chunks": {"flush": 10**9, "chunk": 1 << 22},
        "no message indexes": {"message_index": False},
        "policy, value as base64 float64": {"b64": "movement"},
        "base64 + zstd level 9": {"b64": "movement", "level": 9},
        "base64 + zstd 9 + no message indexes": {"b64": "movement", "level": 9, "message_index": False},
        "every vector as base64 float64": {"b64": "all"},
        "every vector base64, zstd level 9": {"b64": "all", "level": 9},
        "every vector base64, byte planes (schema 3)": {"b64": "shuffled"},
        "every vector base64, byte planes, zstd 9": {"b64": "shuffled", "level": 9},
    }
    base = None
    print(f"  {'lever (one at a time, from schema 2)':52s} {'MB/10k':>8s} {'x v2':>7s} {'write CPU s':>12s}")
    for name, kw in levers.items():
        size, cpu = encoded_size(msgs, **kw)
        base = base or size
        print(f"  {name:52s} {size * per10k / 1e6:8.3f} {size / base:7.3f} {cpu:12.2f}")
    if args.decode:
        print(f"decoding {args.decode} policies of 10 floats (each checked to round-trip):")
        times = decode_times(args.decode)
        ref = times["JSON text, polars split + cast"]
        for name, t in times.items():
            print(f"  {name:40s} {t:6.2f} s  x{t / ref:.2f}")


if __name__ == "__main__":
    main()
