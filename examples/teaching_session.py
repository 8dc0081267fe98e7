"""Recipe: what a taught run asked of its person, and how the person answered (docs/teach.md).

    python -P examples/teaching_session.py RUN_DIR [--bin 100] [--out DIR]

RUN_DIR is a run of `sgim-repro teach` (or its events.mcap). Prints the share of requests answered with a
demonstration, skipped or left unanswered; the person's response times (median, quartiles, per answer); and what
the learner asked for over time: requests per bin of ``--bin`` movements, by request (mimicry, emulation) and
goal type. ``--out DIR`` also writes teaching_requests.csv (one row per request, with its answer) and
teaching_over_time.csv.
"""

import argparse
from pathlib import Path

import polars as pl

from sgim_repro.archive.reader import read_archive

ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
ap.add_argument("run", type=Path, help="a taught run's directory, or its events.mcap")
ap.add_argument("--bin", type=int, default=100, help="movements per bin of the requests over time")
ap.add_argument("--out", type=Path, help="a folder for teaching_requests.csv and teaching_over_time.csv")
args = ap.parse_args()

arc = read_archive(args.run / "events.mcap" if args.run.is_dir() else args.run)
requests = pl.DataFrame([e.to_dict() for e in arc.decoded("teach_request")])
answers = pl.DataFrame(
    [e.to_dict() for e in arc.decoded("teach_answer")],
    schema={"request_id": pl.Int64, "answer": pl.String, "response_time": pl.Float64},
    strict=False,
)
if requests.is_empty():
    raise SystemExit(f"{arc.path}: no request to a person (not a run of `sgim-repro teach`?)")
# a run stopped with a request pending has one request more than answers: its answer is null
asked = requests.join(answers.select("request_id", "answer", "response_time"), on="request_id", how="left")

shares = asked.group_by("answer").agg(requests=pl.len()).with_columns(share=pl.col("requests") / asked.height)
times = (
    asked.filter(pl.col("answer").is_not_null())
    .group_by("answer")
    .agg(
        median_s=pl.col("response_time").median(),
        q25_s=pl.col("response_time").quantile(0.25),
        q75_s=pl.col("response_time").quantile(0.75),
    )
)
over_time = (
    asked.with_columns(bin=(pl.col("movements_before") // args.bin) * args.bin)
    .group_by("bin", "request", "kind")
    .agg(requests=pl.len(), answered=(pl.col("answer") == "demonstration").sum())
    .sort("bin", "request", "kind")
)
with pl.Config(tbl_rows=-1, float_precision=2):
    print(f"{arc.path}: {asked.height} requests to the person{'' if arc.complete else ' (incomplete run)'}")
    print(shares.sort("answer"))
    print(times.sort("answer"))
    print(over_time)

if args.out:
    args.out.mkdir(parents=True, exist_ok=True)
    asked.drop("goal").write_csv(args.out / "teaching_requests.csv")
    over_time.write_csv(args.out / "teaching_over_time.csv")
