"""Run selection: which runs a figure, the claims or the report are computed from, decided in one place.

A selection is exactly one of:

* a published dataset (``dataset="quick"``, ``NAME@VERSION``, a folder or a ``.tar``);
* stored run directories (``runs=FOLDER`` holding ``<algorithm>-s<seed>/events.mcap``);
* the runs of a sweep file (``runs="SWEEP.toml"``), every one already in the run cache;
* fresh seeded runs of a protocol (the default: ``protocol="quick"``), taken from the run cache or made
  by an executor and cached.

:func:`select_runs` returns the checked runs (every algorithm asked for, each with the same seeds, one
config apart from the algorithm and the ``group_by`` field); :func:`select_points` returns the points of
a study (or one point of a selection) with their tables and claims. ``sgim-repro figure``, ``claims`` and
``report`` call these with their options and only print; a notebook calling them with the same arguments
gets the same runs, so the same tables and bytes.

Every bad selection raises a ``ValueError`` whose message is one line naming the value or file at fault:
:class:`~sgim_repro.analysis.run_cache.RunSelectionError` (missing, incomplete or mixed runs, an unknown
protocol, algorithm or seed list, an executor that cannot start), or, from the loaders,
:class:`~sgim_repro.analysis.sweep.SweepError` (a bad sweep file) and ``DatasetError`` (a dataset that
cannot be loaded). Nothing here prints: progress and warnings go to the callbacks given.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Protocol

from ..experiment import ALGORITHMS
from .run_cache import (
    PROTOCOLS,
    RunRecord,
    RunSelectionError,
    check_selection,
    fresh_jobs,
    fresh_runs,
    group_value,
    protocol_config,
    seed_text,
    stored_runs,
)
from .sweep import cached_runs, load_sweep

if TYPE_CHECKING:
    import polars as pl

    from .claims import ClaimsConfig
    from .study import Point

#: ``progress(done, total)``: runs available so far (cache hits count) out of all asked for; called once
#: before any run starts and after each finished run.
ProgressFn = Callable[[int, int], None]
#: ``warn(message)``: one line about something recovered from (a bad cache entry moved aside and recomputed).
WarnFn = Callable[[str], None]


class Executor(Protocol):
    """Where fresh runs execute (:mod:`sgim_repro.analysis.executors`)."""

    def map_runs(self, jobs: list[tuple], on_done: Callable) -> None: ...

    def close(self) -> None: ...


@dataclass(frozen=True)
class Selection:
    """The runs selected, checked.

    Attributes:
        records: the runs, of the algorithms asked for only, in the order the figures read them.
        source: where they came from, in words (e.g. ``18 runs of the tiny protocol (seeds 0,1)``).
        origin: ``dataset``, ``stored`` (a folder of runs), ``sweep`` (a sweep file's cached runs) or
            ``protocol`` (fresh seeded runs).
        groups: with ``group_by``: run id (the ``run`` column of the tables) -> ``field=value``; else None.
        group_by: the field the runs are grouped by (``learner.window``), or None.
        values: with ``group_by``: run id -> the field's value in that run's config.
    """

    records: tuple[RunRecord, ...]
    source: str
    origin: str
    groups: dict[str, str] | None = None
    group_by: str | None = None
    values: dict[str, object] | None = None

    def tables(self, only: Iterable[str] | None = None) -> dict[str, pl.DataFrame]:
        """The tables of the runs (:func:`sgim_repro.archive.tables.tables`), what ``figure`` plots from. With
        ``group_by``, every table with a ``run`` column has a column named by the field (``learner.window``)
        holding its run's value, after ``seed``: a sweep's tables say the swept value on every row."""
        from ..archive.tables import tables

        tabs = tables([r.archive for r in self.records], only=only)
        if self.group_by is None or self.values is None:
            return tabs
        return {name: _with_value(t, self.group_by, self.values) for name, t in tabs.items()}


def _with_value(table: pl.DataFrame, field: str, values: dict[str, object]) -> pl.DataFrame:
    """``table`` with a column ``field``: each row's run's value (from ``values``, run id -> value), after
    ``seed`` (or last); a table without a ``run`` column is returned as it is."""
    import polars as pl

    if "run" not in table.columns or field in table.columns:
        return table
    vals = list(values.values())
    scalar = all(isinstance(v, bool | int | float | str) for v in vals)
    mapping = {k: (v if scalar else repr(v)) for k, v in values.items()}
    keys = pl.DataFrame({"run": list(mapping), field: list(mapping.values())}, strict=False)
    keys = keys.with_columns(pl.col("run").cast(table.schema["run"]))
    out = table.join(keys, on="run", how="left", maintain_order="left")
    cols = [c for c in table.columns]
    at = cols.index("seed") + 1 if "seed" in cols else len(cols)
    return out.select([*cols[:at], field, *cols[at:]])


@dataclass(frozen=True)
class PointSelection:
    """The points of a study (or the one point of a selection), each with its tables and claims.

    Attributes:
        points: the points, the base (the study's first point) first.
        source: where the runs came from, in words.
        protocol: the protocol the runs follow: the one asked for (fresh runs), else the one whose budget
            the stored runs have, or ``custom``.
    """

    points: tuple[Point, ...]
    source: str
    protocol: str

    def atlas(self) -> pl.DataFrame:
        """Claim x point: verdict, tests holding, seeds needed (:func:`sgim_repro.analysis.study.atlas`)."""
        from .study import atlas

        return atlas(list(self.points))

    def final_errors(self) -> pl.DataFrame:
        """Per point, algorithm (its own runs) and kind (``mean``: the mean over the kinds): mean and s.d. of
        the final error, and the number of runs (columns variant, algorithm, kind, mean, sd, runs)."""
        from .study import final_error_table

        return final_error_table(list(self.points))


def select_runs(
    *,
    runs: str | Path | None = None,
    dataset: str | None = None,
    protocol: str = "quick",
    seeds: str | Sequence[int] | None = None,
    algorithms: Iterable[str] | None = None,
    group_by: str | None = None,
    cache: str | Path | None = None,
    executor: str | Executor = "local",
    jobs: int | None = None,
    scheduler: str | None = None,
    progress: ProgressFn | None = None,
    warn: WarnFn | None = None,
) -> Selection:
    """The runs of a dataset, a folder, a sweep file, or fresh seeded runs of a protocol; checked.

    Args:
        runs: a folder of run directories, or a sweep file (``*.toml``) whose runs are all cached.
        dataset: a published dataset: registry name, ``NAME@VERSION``, a folder or a ``.tar``.
        protocol: fresh runs (neither ``runs`` nor ``dataset``): ``quick``, ``paper`` or ``tiny``.
        seeds: fresh runs: ``"0-9"``, ``"0,3,5"`` or a sequence of ints; default the protocol's.
        algorithms: the algorithms needed (default the paper's nine; for stored runs of another world than
            the tabletop arm, every algorithm present); other runs are left out.
        group_by: a config field the runs may differ in (e.g. ``learner.window`` over a sweep);
            ``groups`` then maps each run to its value.
        cache: the run cache folder (default ``$XDG_CACHE_HOME/sgim-repro/runs``).
        executor: fresh runs: ``local`` (``jobs`` processes, default the number of cores), ``dask``
            (``scheduler``, or a local cluster), or an executor object (the caller closes it). Made only
            when a fresh run is asked for.
        progress: ``progress(done, total)`` as runs become available (fresh runs and sweep files).
        warn: one line per bad cache entry moved aside and recomputed (default: stderr).

    Raises:
        RunSelectionError: both ``runs`` and ``dataset``; an unknown protocol, algorithm or seed list; an
            executor that cannot start; runs missing, incomplete, lacking seeds or mixing configs (the
            message names them and the command that makes them).
        SweepError: the sweep file cannot be read or is invalid.
        DatasetError: the dataset cannot be found, fetched or read.
    """
    if dataset is not None and runs is not None:
        raise RunSelectionError("choose one of --dataset and --runs")
    explicit = algorithms is not None
    wanted = _algorithms(algorithms)
    runs = Path(runs) if runs is not None else None
    cache = Path(cache) if cache is not None else None
    folder = None
    if dataset is not None:
        from sgim_repro.datasets import load

        ds = load(dataset)
        recs = [RunRecord.of(arc) for arc in ds.archives()]
        origin, source = "dataset", f"{len(recs)} runs of dataset {ds.name}"
    elif runs is not None and runs.suffix == ".toml":
        sweep = load_sweep(runs)
        recs = cached_runs(sweep, cache, unique=True, progress=progress, warn=warn)
        wanted = tuple(a for a in wanted if a in sweep.algorithms)  # a sweep draws its own algorithms
        origin, source = "sweep", f"{len(recs)} runs of sweep {sweep.name}"
    elif runs is not None:
        recs = stored_runs(runs)
        folder = runs
        origin, source = "stored", f"{len(recs)} stored runs in {runs}"
    else:
        if protocol not in PROTOCOLS:
            raise RunSelectionError(f"unknown protocol {protocol!r}; expected one of {', '.join(PROTOCOLS)}")
        seed_list, text = _seeds(seeds, protocol)
        cfgs = [protocol_config(protocol, a) for a in wanted]
        ex, ours = _executor(executor, jobs, scheduler)
        try:
            recs = fresh_runs(cfgs, seed_list, executor=ex, cache_dir=cache, progress=progress, warn=warn)
        finally:
            if ours:
                ex.close()
        origin, source = "protocol", f"{len(recs)} runs of the {protocol} protocol (seeds {text})"
    wanted = _present_if_other_world(recs, explicit, wanted)
    check_selection(recs, wanted, folder, group_by=group_by)
    n_all = len(recs)
    recs = [r for r in recs if r.algorithm in wanted]
    if len(recs) < n_all:  # say how many are drawn: "10 of 14 stored runs in runs/ (sgim-acts)"
        source = source.replace(f"{n_all} ", f"{len(recs)} of {n_all} ", 1) + f" ({', '.join(wanted)})"
    groups = None
    if group_by is not None:
        from ..archive.tables import run_ids
        from ..config import get_value

        ids = run_ids([r.archive for r in recs])
        groups = {rid: group_value(r.config, group_by) for rid, r in zip(ids, recs, strict=True)}
        values = {rid: get_value(r.config, group_by) for rid, r in zip(ids, recs, strict=True)}
        return Selection(tuple(recs), source, origin, groups, group_by, values)
    return Selection(tuple(recs), source, origin, groups)


def select_points(
    *,
    runs: str | Path | None = None,
    dataset: str | None = None,
    protocol: str = "quick",
    seeds: str | Sequence[int] | None = None,
    group_by: str | None = None,
    cache: str | Path | None = None,
    executor: str | Executor = "local",
    jobs: int | None = None,
    scheduler: str | None = None,
    progress: ProgressFn | None = None,
    warn: WarnFn | None = None,
    claims: ClaimsConfig | None = None,
) -> PointSelection:
    """The points of a study with ``group_by``, else the one point of :func:`select_runs` (all nine
    algorithms); each point with its tables and claims (what ``claims`` and ``report`` print).

    With ``group_by``, ``runs`` is a study or sweep file (its points: ``variant``, or one of its fields) or a
    folder of point folders ``<point>/<algorithm>-s<seed>/`` (``variant``); a point lacking an algorithm
    borrows the base's runs. Without, the point is labelled by the protocol (fresh runs) or ``runs``. The
    other arguments are :func:`select_runs`'s; ``claims`` configures the claims' statistics.

    Raises:
        RunSelectionError: as :func:`select_runs`; ``group_by`` without ``runs``, or a ``group_by`` the
            study does not group by.
        SweepError: the sweep file cannot be read or is invalid.
        DatasetError: the dataset cannot be found, fetched or read.
    """
    from .study import build_points

    if dataset is not None and runs is not None:
        raise RunSelectionError("choose one of --dataset and --runs")
    if group_by is not None:
        if runs is None:
            raise RunSelectionError("--group-by needs --runs STUDY.toml or a folder of point folders")
        raw = _study(Path(runs), group_by, Path(cache) if cache is not None else None, progress, warn)
        source = f"{sum(len(r) for _, r in raw)} runs in {len(raw)} points of {runs}"
    else:
        sel = select_runs(
            runs=runs,
            dataset=dataset,
            protocol=protocol,
            seeds=seeds,
            cache=cache,
            executor=executor,
            jobs=jobs,
            scheduler=scheduler,
            progress=progress,
            warn=warn,
        )
        raw = [(protocol if sel.origin == "protocol" else "runs", list(sel.records))]
        source = sel.source
    points = build_points(raw, claims)
    if runs is not None or dataset is not None:
        budget = int(points[0].tables["runs"]["movements"].max())
        protocol = next((p for p, v in PROTOCOLS.items() if v["movements"] == budget), "custom")
    return PointSelection(tuple(points), source, protocol)


def _algorithms(algorithms: Iterable[str] | None) -> tuple[str, ...]:
    from ..experiment import ALGORITHM_EXPECT, is_algorithm

    if algorithms is None:
        return tuple(ALGORITHMS)
    wanted = tuple(dict.fromkeys([algorithms] if isinstance(algorithms, str) else algorithms))
    bad = [a for a in wanted if not is_algorithm(a)]
    if bad:
        raise RunSelectionError(f"unknown algorithm(s) {', '.join(map(repr, bad))}; expected {ALGORITHM_EXPECT}")
    return wanted


def _present_if_other_world(recs: Sequence[RunRecord], explicit: bool, wanted: tuple[str, ...]) -> tuple[str, ...]:
    """Without ``algorithms``, runs of another world than the tabletop arm (whose teachers the paper's nine
    algorithms need) are drawn as they are: every algorithm present, in the canonical order."""
    from ..experiment import algorithm_order

    if explicit or not recs or any(r.config.env == "tabletop" for r in recs):
        return wanted
    return tuple(algorithm_order({r.algorithm for r in recs}))


def _seeds(seeds: str | Sequence[int] | None, protocol: str) -> tuple[list[int], str]:
    """The seed list and its text for the source line (the text as given, else the list's)."""
    from ..inputs import InputError, parse_seed_list

    if seeds is None or (isinstance(seeds, str) and not seeds):
        out = list(PROTOCOLS[protocol]["seeds"])
        return out, seed_text(set(out))
    if isinstance(seeds, str):
        try:
            return parse_seed_list(seeds, "--seeds"), seeds
        except InputError as exc:
            raise RunSelectionError(str(exc)) from None
    vals = list(seeds)
    if not vals or not all(isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in vals):
        raise RunSelectionError(f"seeds must be non-negative integers, got {seeds!r}")
    out = sorted(set(vals))
    return out, seed_text(set(out))


@dataclass(frozen=True)
class SweepRun:
    """What :func:`run_sweep` did.

    Attributes:
        made: runs made now (the others were in the cache).
        total: runs of the sweep.
        records: every run of the sweep, in the sweep's job order (``sweep.jobs``), from the cache.
        labels: the grid point of each record (``sweep.labels``).
    """

    made: int
    total: int
    records: tuple[RunRecord, ...]
    labels: tuple[str, ...]


def run_sweep(
    sweep,
    *,
    cache: str | Path | None = None,
    executor: str | Executor = "local",
    jobs: int | None = None,
    scheduler: str | None = None,
    progress: ProgressFn | None = None,
    warn: WarnFn | None = None,
    records: bool = True,
) -> SweepRun:
    """Make every run of ``sweep`` (a :class:`~sgim_repro.analysis.sweep.Sweep`) not in the cache yet.

    The executor (as :func:`select_runs`) is made only when a run is missing; rerunning a finished sweep
    starts no run. ``records=False``: a finished sweep's runs are not read back (``records`` is empty).

    Raises:
        RunSelectionError: an executor that cannot start, or a worker that returns a bad run.
    """
    from .sweep import status

    cache = Path(cache) if cache is not None else None
    done, total, _ = status(sweep, cache)
    pairs = [(c, s) for c, s, _ in sweep.jobs]
    if done < total:
        ex, ours = _executor(executor, jobs, scheduler)
        try:
            recs = fresh_jobs(pairs, executor=ex, cache_dir=cache, progress=progress, warn=warn)
        finally:
            if ours:
                ex.close()
    else:
        recs = fresh_jobs(pairs, cache_dir=cache, warn=warn) if records else []
    return SweepRun(total - done, total, tuple(recs), tuple(sweep.labels) if recs else ())


def copy_runs(result: SweepRun, out: str | Path) -> list[Path]:
    """Copy a sweep's runs to ``out/<grid point>/<algorithm>-s<seed>/``; an existing copy of the same run (the
    same archive bytes) is kept, any other folder there is refused (SweepError). Each copy is staged beside its
    destination and renamed into place.

    Returns the run folders written now.
    """
    import shutil

    from ..storage import staging_folder
    from .sweep import SweepError, is_folder_name

    written = []
    for r, label in zip(result.records, result.labels, strict=True):
        if not is_folder_name(label):  # load_sweep refuses such labels; a Sweep built by hand may not
            raise SweepError(f"sweep point {label!r} cannot name a folder inside {out}")
        dest = Path(out) / label / f"{r.algorithm}-s{r.seed}"
        if dest.exists() or dest.is_symlink():
            if _same_archive(dest / r.archive.path.name, r.archive.path):
                continue  # this run, copied before
            raise SweepError(
                f"{dest} exists and is not this sweep's run (its {r.archive.path.name} differs): move it away, or "
                "give another --out"
            )
        dest.parent.mkdir(parents=True, exist_ok=True)
        tmp = staging_folder(dest)
        try:
            shutil.copytree(r.archive.path.parent, tmp, dirs_exist_ok=True)
            tmp.rename(dest)
            written.append(dest)
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
    return written


def _same_archive(a: Path, b: Path) -> bool:
    """Both are regular files (no link) with the same bytes."""
    try:
        if a.is_symlink() or not a.is_file() or a.stat().st_size != b.stat().st_size:
            return False
        return a.read_bytes() == b.read_bytes()
    except OSError:
        return False


def _executor(executor: str | Executor, jobs: int | None, scheduler: str | None) -> tuple[Executor, bool]:
    """(the executor, whether it is ours to close)."""
    if not isinstance(executor, str):
        return executor, False
    from .executors import make_executor

    try:
        return make_executor(executor, jobs=jobs, scheduler=scheduler), True
    except (ValueError, RuntimeError) as exc:
        raise RunSelectionError(str(exc)) from None


def _study(
    runs: Path, group_by: str, cache: Path | None, progress: ProgressFn | None, warn: WarnFn | None
) -> list[tuple[str, list[RunRecord]]]:
    """The points of a sweep file (from the cache) or of a folder's subfolders, ``group_by`` checked."""
    from .study import points_of_folder, points_of_sweep

    if runs.suffix == ".toml":
        sweep = load_sweep(runs)
        if group_by not in ("variant", "point", *sweep.fields):
            raise RunSelectionError(
                f"--group-by {group_by!r}: a sweep's claims group by its points: use variant or one of "
                f"{', '.join(sweep.fields) or '(no fields)'}"
            )
        return points_of_sweep(sweep, cache, progress=progress, warn=warn)
    if group_by not in ("variant", "point"):
        raise RunSelectionError(f"--group-by {group_by!r}: a folder of point folders groups by folder: use variant")
    return points_of_folder(runs)
