"""Archives as polars tables (the eight tables of the record), with documented schemas.

Every table has a ``run`` column (``<algorithm>-s<seed>``). Vector fields (policies, goals, outcome
values) are ``List(Float64)``; ``teacher`` is null for non-social strategies. The ``evaluations`` table
is long: one row per (evaluation, outcome type), plus the type ``"mean"`` for the mean over types.
Decoding goes through ``polars.read_ndjson`` with an explicit schema (never inferred), and is checked: a
message that does not decode to its schema (a foreign or damaged record: missing fields, wrong types or
shapes) raises :class:`~sgim_repro.archive.reader.ArchiveError` naming the archive, never a wrong table.
"""

from __future__ import annotations

import io
import types
import typing
from collections.abc import Iterable

import polars as pl

from ..events import (
    Decision,
    Demonstration,
    EpisodeCompetence,
    Event,
    InterestUpdate,
    Movement,
    RegionSplit,
)
from .reader import Archive, ArchiveError

#: table name -> event type (the evaluations and runs tables are built separately)
EVENT_TABLES: dict[str, type[Event]] = {
    "decisions": Decision,
    "demonstrations": Demonstration,
    "movements": Movement,
    "episodes": EpisodeCompetence,
    "interest": InterestUpdate,
    "splits": RegionSplit,
}
TABLE_NAMES = ("runs", *EVENT_TABLES, "evaluations")
#: Fields of a run's start event that identify it (the runs table's, and `sgim-repro inspect`'s).
RUN_FIELDS = ("algorithm", "seed", "config_hash", "world_key", "world_data_hash", "package_version")

RUNS_SCHEMA = {
    "run": pl.String,
    "algorithm": pl.String,
    "seed": pl.Int64,
    "config_hash": pl.String,
    "world_key": pl.String,
    "world_data_hash": pl.String,
    "package_version": pl.String,
    "complete": pl.Boolean,
    "movements": pl.Int64,
    "episodes": pl.Int64,
    "final_mean_error": pl.Float64,
}
EVALUATIONS_SCHEMA = {
    "run": pl.String,
    "movement": pl.Int64,
    "episode": pl.Int64,
    "kind": pl.String,
    "error": pl.Float64,
}


def _dtype(tp: typing.Any) -> pl.DataType:
    origin = typing.get_origin(tp)
    if tp is int:
        return pl.Int64()
    if tp is float:
        return pl.Float64()
    if tp is str:
        return pl.String()
    if tp is bool:
        return pl.Boolean()
    if origin is tuple:
        return pl.List(_dtype(typing.get_args(tp)[0]))
    if origin in (typing.Union, types.UnionType):
        return _dtype(next(a for a in typing.get_args(tp) if a is not type(None)))
    raise TypeError(f"no polars type for {tp!r}")


def event_schema(cls: type[Event]) -> dict[str, pl.DataType]:
    """The polars schema of an event type's messages (field order kept)."""
    import dataclasses

    hints = typing.get_type_hints(cls)
    return {f.name: _dtype(hints[f.name]) for f in dataclasses.fields(cls)}


def schemas() -> dict[str, dict[str, pl.DataType]]:
    """Every table's schema, ``run`` column first."""
    out = {"runs": dict(RUNS_SCHEMA)}
    for name, cls in EVENT_TABLES.items():
        out[name] = {"run": pl.String(), **event_schema(cls)}
    out["evaluations"] = dict(EVALUATIONS_SCHEMA)
    return out


def _event_frame(arc: Archive, cls: type[Event]) -> pl.DataFrame:
    """The messages of one event type as a DataFrame, checked: one row per message, no null where the
    schema has none (a missing field), strings where it has strings (polars would cast a number)."""
    schema = event_schema(cls)
    msgs = arc.raw.get(cls.TOPIC, [])
    if not msgs:
        return pl.DataFrame(schema=schema)
    blob = b"\n".join(msgs)
    try:
        df = pl.read_ndjson(io.BytesIO(blob), schema=schema)
    except pl.exceptions.PolarsError as exc:
        why = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
        raise ArchiveError(f"{arc.path}: its {cls.TOPIC} messages do not match their schema: {why}") from None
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
        raise ArchiveError(f"{arc.path}: its {cls.TOPIC} messages do not match their schema: {'; '.join(bad)}")
    return df


def run_id(arc: Archive) -> str:
    """``<algorithm>-s<seed>`` from the archive's start event."""
    st = arc.started()
    return f"{st.algorithm}-s{st.seed}" if st else arc.path.parent.name


def run_ids(archives: list[Archive]) -> list[str]:
    """The ``run`` column value of each archive: ``<algorithm>-s<seed>``, plus ``-<config hash>`` where
    several archives share algorithm and seed (a sweep)."""
    base = [run_id(a) for a in archives]
    dup = {b for b in base if base.count(b) > 1}
    out = []
    for b, a in zip(base, archives, strict=True):
        st = a.started()
        out.append(f"{b}-{st.config_hash}" if b in dup and st else b)
    return out


def tables(archives: Iterable[Archive], only: Iterable[str] | None = None) -> dict[str, pl.DataFrame]:
    """The eight tables of a set of archives (each concatenated over runs, in the given order).

    ``only``: build just these tables (``runs`` and ``evaluations`` are always built).

    Raises:
        ValueError: an unknown table name in ``only``.
    """
    sch = schemas()
    want = set(TABLE_NAMES if only is None else (*only, "runs", "evaluations"))
    if want - set(TABLE_NAMES):
        raise ValueError(
            f"unknown table(s) {', '.join(sorted(want - set(TABLE_NAMES)))}; expected {', '.join(TABLE_NAMES)}"
        )
    parts: dict[str, list[pl.DataFrame]] = {n: [] for n in TABLE_NAMES if n in want}
    archives = list(archives)
    for arc, rid in zip(archives, run_ids(archives), strict=True):
        for name, cls in EVENT_TABLES.items():
            if name not in want:
                continue
            df = _event_frame(arc, cls)
            parts[name].append(df.select(pl.lit(rid, pl.String).alias("run"), pl.all()))
        rows = []
        for e in arc.messages("evaluation"):
            for kind, err in sorted(e["errors"].items()):
                rows.append((rid, e["movement"], e["episode"], kind, err))
            rows.append((rid, e["movement"], e["episode"], "mean", e["mean_error"]))
        parts["evaluations"].append(pl.DataFrame(rows, schema=sch["evaluations"], orient="row"))
        st = arc.started()
        fin = arc.message("run_finished", 0) if arc.raw.get("run_finished") else None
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
