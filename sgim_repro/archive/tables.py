"""Archives as polars tables (the eight tables of the record), with documented schemas (docs/analysis.md).

Every table starts with the columns :data:`KEY_COLUMNS`: ``run`` (``<algorithm>-s<seed>``, plus
``-<config hash>`` where two runs share both), ``algorithm`` and ``seed`` (of the run's start event), so
that no analysis needs a join with the runs table to group by algorithm or seed. Vector fields (policies,
goals, outcome values) are ``List(Float64)``; ``teacher`` is null for non-social strategies. ``kind`` is the
outcome type (``throw``, ``place``, ...), the record's word. The ``evaluations`` table is long: one row per
(evaluation, kind), plus the kind ``"mean"`` for the mean over the kinds; its ``movement`` column is the
number of movements executed when evaluated (the record's ``movements_after``), a learning curve's x.

The six event tables of an archive come from its columnar copy where it has one (schema 4 on: Parquet
attachments, :mod:`~sgim_repro.archive.columnar`; schema- and row-count-checked here, checked row by row
against the messages by ``Archive.check`` and so by ``verify``), else from its messages, each decoded and
checked by :func:`~sgim_repro.events.decoder` (older schemas, and a run killed before its archive was closed).
The runs and evaluations tables (a row per run, a few per evaluation) always come from their events. A
message that does not decode to its schema (a foreign or damaged record) raises
:class:`~sgim_repro.archive.reader.ArchiveError` naming the archive, never a wrong table.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

import numpy as np
import polars as pl

from .columnar import (
    EVALUATION_COLUMNS,
    EVENT_TABLES,
    RUN_COLUMNS,
    copies_of,
    copy_of,
    evaluations_frame,
    event_schema,
    frame,
    messages_frame,
    run_frame,
)
from .reader import Archive, ArchiveError, read_archive, read_archive_summary

#: The version of the tables' code: anything that changes a table's content or schema bumps it (a cache of
#: tables is keyed by it, with the archives' sha256).
TABLE_VERSION = 4
TABLE_NAMES = ("runs", *EVENT_TABLES, "evaluations")
#: The columns every table starts with: the run and, from its start event, its algorithm and seed (null for
#: an archive without one).
KEY_COLUMNS: dict[str, pl.DataType] = {"run": pl.String(), "algorithm": pl.String(), "seed": pl.Int64()}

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
EVALUATIONS_SCHEMA = {**KEY_COLUMNS, **EVALUATION_COLUMNS}


def schemas() -> dict[str, dict[str, pl.DataType]]:
    """Every table's schema, the :data:`KEY_COLUMNS` first (``run``, ``algorithm``, ``seed``)."""
    out = {"runs": dict(RUNS_SCHEMA)}
    for name, cls in EVENT_TABLES.items():
        out[name] = {**KEY_COLUMNS, **event_schema(cls)}
    out["evaluations"] = dict(EVALUATIONS_SCHEMA)
    return out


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


def _names(bases: list[str], hashes: list[str | None]) -> list[str]:
    dup = {b for b in bases if bases.count(b) > 1}
    return [f"{b}-{h}" if b in dup and h else b for b, h in zip(bases, hashes, strict=True)]


class _Builder:
    """The tables of archives taken one by one; the run column last."""

    def __init__(self, want: set[str]) -> None:
        self.events = {n: c for n, c in EVENT_TABLES.items() if n in want}
        self.parts: dict[str, list[pl.DataFrame]] = {n: [] for n in self.events}
        self.codes: dict[str, list[np.ndarray]] = {n: [] for n in self.events}
        self.bases: list[str] = []
        self.hashes: list[str | None] = []
        self.algorithms: list[str | None] = []
        self.seeds: list[int | None] = []
        self.runs: list[dict] = []
        self.evals: list[pl.DataFrame] = []
        self.eval_codes: list[np.ndarray] = []

    def add(self, arc: Archive, copy: dict[str, pl.DataFrame] | None = None) -> None:
        k = len(self.bases)
        if copy is None:
            try:
                copy = copy_of(arc)
            except ValueError as exc:
                raise ArchiveError(f"{arc.path}: {exc}") from None
        if copy is not None:
            rows = copy["run"].to_dicts()
        else:
            st = arc.started()  # a start event that does not decode is the first error
            fin = arc.decode("run_finished", 0) if arc.count("run_finished") else None
            rows = run_frame(st, fin, arc.count("movement"), arc.count("episode")).to_dicts()
        # no start event: a row of its counts alone
        run = (
            rows[0]
            if rows
            else {**dict.fromkeys(RUN_COLUMNS), "movements": arc.count("movement"), "episodes": arc.count("episode")}
        )
        for name, cls in self.events.items():
            df = copy[name] if copy is not None else _from_messages(arc, cls)
            self.parts[name].append(df)
            self.codes[name].append(np.full(df.height, k, np.int64))
        named = run["algorithm"] is not None
        self.bases.append(f"{run['algorithm']}-s{run['seed']}" if named else arc.path.parent.name)
        self.hashes.append(run["config_hash"])
        self.algorithms.append(run["algorithm"])
        self.seeds.append(run["seed"])
        ev = copy["evaluations"] if copy is not None else evaluations_frame(arc.decoded("evaluation"))
        self.evals.append(ev)
        self.eval_codes.append(np.full(ev.height, k, np.int64))
        self.runs.append({**run, "complete": arc.complete})

    def finish(self) -> dict[str, pl.DataFrame]:
        sch = schemas()
        names = _names(self.bases, self.hashes)
        keys = pl.DataFrame([names, self.algorithms, self.seeds], schema=KEY_COLUMNS, orient="col")
        out = {
            "runs": pl.DataFrame(
                [{"run": r, **row} for r, row in zip(names, self.runs, strict=True)], schema=sch["runs"]
            )
        }
        for name in self.events:
            if not self.parts[name]:
                out[name] = pl.DataFrame(schema=sch[name])
                continue
            df = pl.concat(self.parts[name])
            out[name] = pl.concat([keys[np.concatenate(self.codes[name])], df], how="horizontal")
        if self.evals:
            codes = np.concatenate(self.eval_codes)
            out["evaluations"] = pl.concat([keys[codes], pl.concat(self.evals)], how="horizontal")
        else:
            out["evaluations"] = pl.DataFrame(schema=sch["evaluations"])
        return {n: out[n] for n in TABLE_NAMES if n in out}


def tables(archives: Iterable[Archive | str | Path], only: Iterable[str] | None = None) -> dict[str, pl.DataFrame]:
    """The eight tables of a set of archives (each concatenated over runs, in the given order).

    ``only``: build just these tables (``runs`` and ``evaluations`` are always built). ``archives`` is read
    once, in order, in groups of :data:`GROUP` (a generator that reads each lazily keeps at most a group in memory
    besides the tables; their columnar copies are read together); an item may be an archive's path: a whole schema-4 archive is then read from its summary and its
    columnar copy alone, its chunks CRC-checked but not decompressed (but the two that hold its start and end
    events); any other, record by record (:func:`~sgim_repro.archive.reader.read_archive`). The tables are the
    same either way.

    Raises:
        ValueError: an unknown table name in ``only``.
        ArchiveError: an archive that cannot be read, a message that does not match its schema, or a columnar
            copy that is damaged (the first archive, in order).
    """
    want = set(TABLE_NAMES if only is None else (*only, "runs", "evaluations"))
    if want - set(TABLE_NAMES):
        raise ValueError(
            f"unknown table(s) {', '.join(sorted(want - set(TABLE_NAMES)))}; expected {', '.join(TABLE_NAMES)}"
        )
    b = _Builder(want)
    group: list[tuple[Archive, Path | None]] = []
    items = iter(archives)
    while True:
        try:
            item = next(items, None)
            if item is None:
                break
            group.append((item, None) if isinstance(item, Archive) else _read(Path(item)))
        except Exception:
            _add_group(b, group)  # an earlier archive's error comes first
            raise
        if len(group) == GROUP:
            _add_group(b, group)
            group = []
    _add_group(b, group)
    return b.finish()


#: Archives whose columnar copies are read together (:func:`~sgim_repro.archive.columnar.copies_of`); this
#: many archives' copies are held at once. benchmarks/bench_tables.py on quick@2: 64 gave cold tables 0.27x the
#: walk but 2.25x the tables' memory (warm process), 16 gave 0.34x and 1.88x, 8 0.45x and 1.73x, one at a time
#: 0.63x and 1.65x.
GROUP = 16


def _add_group(b: _Builder, group: list[tuple[Archive, Path | None]]) -> None:
    """Add the archives of ``group`` in order, their copies read together where they check out; an archive read
    from its summary (its path given) whose copy does not check out alone is read again record by record."""
    copies = copies_of([arc for arc, _ in group])
    for (arc, path), copy in zip(group, copies, strict=True):
        if copy is None and path is not None:
            try:
                copy = copy_of(arc)
            except ValueError:
                copy = None
            if copy is None:
                arc = read_archive(path)
        b.add(arc, copy)


def _from_messages(arc: Archive, cls: type) -> pl.DataFrame:
    """An event table from an archive's messages: in bulk (:func:`~sgim_repro.archive.columnar.messages_frame`),
    or, if a message does not match, decoded one by one, which names it (or, should they all decode after all,
    gives the same frame)."""
    df = (
        messages_frame(cls, arc.message_bytes(cls.TOPIC), arc.forms.get(cls.TOPIC, 2)) if arc.count(cls.TOPIC) else None
    )
    return df if df is not None else frame(cls, arc.decoded(cls.TOPIC))


def _read(path: Path) -> tuple[Archive, Path | None]:
    """An archive's file for its tables: its summary alone where it is whole and checks out
    (:func:`~sgim_repro.archive.reader.read_archive_summary`), with its path (its copy then decides whether that
    suffices: :func:`_add_group`); else read record by record, with no path."""
    arc = read_archive_summary(path)
    return (arc, path) if arc is not None else (read_archive(path), None)
