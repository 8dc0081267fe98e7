"""``sgim-repro figure``, ``claims``, ``report`` and ``cache``: from runs to the paper's results.

Which runs a command uses is decided by :mod:`sgim_repro.analysis.selection` (``select_runs``,
``select_points``); the commands here parse their options, pass them on, and print.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Annotated, Literal

import typer

from .common import complete_algorithm, fail, refuse_overwrite

DatasetOpt = Annotated[
    str | None,
    typer.Option(
        "--dataset", help="Use a published dataset: a registry name (quick), NAME@VERSION, a folder or a .tar."
    ),
]
RunsOpt = Annotated[
    Path | None,
    typer.Option(
        "--runs",
        help="Use stored runs: a folder of run directories, or a sweep file (SWEEP.toml) whose runs are cached.",
    ),
]
ExecutorOpt = Annotated[
    Literal["local", "dask"], typer.Option("--executor", help="Where fresh runs execute: local (processes) or dask.")
]
SchedulerOpt = Annotated[
    str | None, typer.Option("--scheduler", help="Dask scheduler address (default: a local cluster on loopback).")
]
SeedsOpt = Annotated[
    str | None,
    typer.Option("--seeds", help="Fresh runs for these seeds (0-9 or 0,3,5; at most 10,000); default: the protocol's."),
]
ProtocolOpt = Annotated[
    Literal["quick", "paper", "tiny"],
    typer.Option(
        "--protocol",
        help="Fresh runs: quick (8 seeds x 2,000 movements, for looking), paper (46 x 10,000: decides the claims) or "
        "tiny (2 x 300).",
    ),
]
JobsOpt = Annotated[
    int,
    typer.Option("--jobs", min=1, help="Worker processes for fresh runs, one run each (default: the number of cores)."),
]
CacheOpt = Annotated[
    Path | None,
    typer.Option("--cache", help="Run cache folder (default: sgim-repro/runs in $XDG_CACHE_HOME, or in ~/.cache)."),
]


def _selection_stage(options: dict) -> tuple[str, object]:
    """(the stage's words, the line of its first count) for selecting the runs of ``options``."""
    runs, dataset, protocol = options.get("runs"), options.get("dataset"), options.get("protocol")
    if dataset is not None:
        return f"loading dataset {dataset}", None
    if runs is not None and Path(runs).suffix == ".toml":
        what = f"the cached runs of {runs}"
        return f"reading {what}", lambda done, total: f"reading {what}: {total} runs"
    if runs is not None:
        return f"reading the stored runs in {runs}", None
    what = f"the {protocol} protocol"
    return (
        f"runs of {what}",
        lambda done, total: f"{total} runs of {what}: {done} in the run cache, {total - done} to make now",
    )


def executor_from(kind: str, jobs: int | None, scheduler: str | None):
    """The executor of --executor / --jobs / --scheduler (errors before any run starts), for ``sweep run``;
    figure, claims and report pass the options to the run selection, which makes its executor itself."""
    from sgim_repro.analysis.executors import make_executor

    try:
        return make_executor(kind, jobs=jobs, scheduler=scheduler)
    except (ValueError, RuntimeError) as exc:
        fail(str(exc))


def _select(function, stages, **options):
    """Call a run-selection function of :mod:`sgim_repro.analysis.selection` as a stage of ``stages`` (a
    :class:`~sgim_repro.cli.progress.Stages`); a bad selection is one line ``error: ...``, exit 2."""
    text, counted = _selection_stage(options)
    try:
        with stages.stage(text, counted=counted) as update:
            return function(progress=update, **options)
    except ValueError as exc:  # RunSelectionError, SweepError, DatasetError: one line naming the value or file
        fail(str(exc))


def figure_command(
    number: Annotated[str, typer.Argument(help="Figure: 3 (3a and 3b), 4 (4a and 4b), 5, or all.")],
    dataset: DatasetOpt = None,
    runs: RunsOpt = None,
    seeds: SeedsOpt = None,
    protocol: ProtocolOpt = "quick",
    jobs: JobsOpt = None,  # type: ignore[assignment]
    cache: CacheOpt = None,
    out: Annotated[Path, typer.Option("--out", help="Folder for the images (PNG, SVG) and tables (CSV).")] = Path(
        "figures"
    ),
    group_by: Annotated[
        str | None,
        typer.Option(
            "--group-by", help="Figure 3 over a sweep: one panel per value of this field (e.g. learner.window)."
        ),
    ] = None,
    executor: ExecutorOpt = "local",
    scheduler: SchedulerOpt = None,
    algorithms: Annotated[
        list[str] | None,
        typer.Option(
            "--algorithms",
            "-a",
            help="The algorithms to draw (repeat, or commas: sgim-d,sagg-riac,sgim-acts). Default: the paper's nine "
            "(stored runs of another world: the algorithms present); figures 4 and 5 draw sgim-acts.",
            autocompletion=complete_algorithm,
        ),
    ] = None,
    force: Annotated[bool, typer.Option("--force", help="Overwrite the figure's existing files in --out.")] = False,
    quiet: Annotated[
        bool, typer.Option("--quiet", "-q", help="No progress on stderr (no bar, no stage lines).")
    ] = False,
) -> None:
    """Draw a figure of the paper from run archives: stored (--runs) or fresh seeded runs (cached).

    Writes figN.csv (the numbers plotted) and the images under --out; existing ones are never
    overwritten without --force. The same runs always give the same bytes, whether stored or fresh.

    Examples:
      sgim-repro figure 3                  # the quick protocol's runs, cached
      sgim-repro figure all --protocol paper --jobs 2
      sgim-repro figure 4 --runs runs/
      sgim-repro figure 3 --dataset quick  # the shipped dataset: no runs
      sgim-repro figure 3 --runs window.toml --group-by learner.window
      sgim-repro figure 3 --runs runs-d -a sgim-d,sagg-riac,sgim-acts
    """
    from sgim_repro.analysis.selection import select_runs
    from sgim_repro.paper_figures import FIGURES, make, needed_algorithms

    numbers = list(FIGURES) if number == "all" else [number]
    if any(n not in FIGURES for n in numbers):
        fail(f"unknown figure {number!r}; expected one of {', '.join(FIGURES)} or all")
    t0 = time.perf_counter()
    if group_by is not None and numbers != ["3"]:
        fail("--group-by is for figure 3")
    refuse_overwrite(_figure_files(out, numbers), force)
    if algorithms:
        wanted = tuple(dict.fromkeys(a.strip() for item in algorithms for a in item.split(",") if a.strip()))
        if any(n in ("4", "5") for n in numbers) and "sgim-acts" not in wanted:
            fail("figures 4 and 5 draw sgim-acts: add it to --algorithms")
    elif "3" in numbers:
        wanted = None  # the library's default: the paper's nine, or what another world's runs hold
    else:
        wanted = needed_algorithms(numbers)
    from .progress import Stages

    stages = Stages("figure", quiet)
    sel = _select(
        select_runs,
        stages,
        runs=runs,
        dataset=dataset,
        protocol=protocol,
        seeds=seeds,
        algorithms=wanted,
        group_by=group_by,
        cache=cache,
        executor=executor,
        jobs=jobs,
        scheduler=scheduler,
    )
    with stages.stage(f"reading the tables of {len(sel.records)} runs"):
        tabs = sel.tables()
    written = []
    for n in numbers:
        with stages.stage(f"drawing figure {n}"):
            written += make(n, tabs, out, sel.groups)
    for p in written:
        typer.echo(f"wrote {p}")
    typer.echo(f"from {sel.source} in {time.perf_counter() - t0:.0f} s")


def _figure_files(out: Path, numbers: list[str]) -> list[Path]:
    """The files of figures ``numbers`` that exist in ``out``: figN.csv and the images figN[a-z].png/.svg."""
    import re

    names = re.compile(rf"fig({'|'.join(map(re.escape, numbers))})[a-z]?\.(csv|png|svg)")
    return sorted(p for p in out.iterdir() if names.fullmatch(p.name)) if out.is_dir() else []


GroupByOpt = Annotated[
    str | None,
    typer.Option(
        "--group-by",
        help="A study or sweep (--runs STUDY.toml, or a folder of <point>/<algorithm>-s<seed>/ runs): one result "
        "per point ('variant', or a swept field).",
    ),
]


def _points(stages, **options):
    """The points of :func:`~sgim_repro.analysis.selection.select_points` (claims, report), with their tables and
    claims, as one stage of ``stages``."""
    from sgim_repro.analysis.selection import select_points

    return _select(select_points, stages, **options)


def claims_command(
    dataset: DatasetOpt = None,
    runs: RunsOpt = None,
    seeds: SeedsOpt = None,
    protocol: ProtocolOpt = "quick",
    jobs: JobsOpt = None,  # type: ignore[assignment]
    cache: CacheOpt = None,
    group_by: GroupByOpt = None,
    as_json: Annotated[
        bool, typer.Option("--json", help="Print JSON: one object per claim (per point with --group-by).")
    ] = False,
    executor: ExecutorOpt = "local",
    scheduler: SchedulerOpt = None,
    out: Annotated[
        Path | None,
        typer.Option("--out", help="Also write the verdicts into this folder as claims.json (what --json prints)."),
    ] = None,
    force: Annotated[bool, typer.Option("--force", help="Overwrite claims.json in --out.")] = False,
    quiet: Annotated[
        bool, typer.Option("--quiet", "-q", help="No progress on stderr (no bar, no stage lines).")
    ] = False,
) -> None:
    """Decide the paper's eight claims on runs, each by its statistic (docs/claims.md), and print the final errors.

    Each claim is holds, fails or undecided (too few seeds for the effect seen; the seeds it would need
    are printed). Exit status 1 when a claim the protocol is expected to show fails: only the paper
    protocol expects claims (all eight); quick and tiny are for looking. With --runs, the protocol is
    read from the runs' budget. With --group-by, one column per point of a study: the claims atlas.

    Examples:
      sgim-repro claims --dataset quick --json
      sgim-repro claims --protocol paper --jobs 2
      sgim-repro claims --runs docs/study/paper.toml --group-by variant
      sgim-repro claims --dataset quick --out results/  # results/claims.json
    """
    from sgim_repro.analysis.verdicts import Verdicts

    from .common import writable_folder
    from .progress import Stages

    if out is not None:
        refuse_overwrite([out / "claims.json"], force)
    sel = _points(
        Stages("claims", quiet),
        runs=runs,
        dataset=dataset,
        protocol=protocol,
        seeds=seeds,
        group_by=group_by,
        cache=cache,
        executor=executor,
        jobs=jobs,
        scheduler=scheduler,
    )
    verdicts = Verdicts(sel, by_point=group_by is not None)
    payload = json.dumps(verdicts.to_json(), indent=2)
    typer.echo(payload if as_json else verdicts.text())
    if out is not None:
        from sgim_repro.storage import write_bytes_atomic

        writable_folder(out, "--out")
        write_bytes_atomic(out / "claims.json", (payload + "\n").encode())
        typer.echo(f"wrote {out / 'claims.json'}", err=True)
    if verdicts.failed:
        typer.echo(
            f"claim(s) {verdicts.failed}, expected on the {sel.protocol} protocol, fail (a finding; see "
            "docs/reproduction.md)",
            err=True,
        )
        raise typer.Exit(1)


def report_command(
    out: Annotated[
        Path, typer.Option("--out", help="Folder for reproduction.md, reproduction.html and reproduction_files/.")
    ],
    dataset: DatasetOpt = None,
    runs: RunsOpt = None,
    seeds: SeedsOpt = None,
    protocol: ProtocolOpt = "quick",
    jobs: JobsOpt = None,  # type: ignore[assignment]
    cache: CacheOpt = None,
    group_by: GroupByOpt = None,
    force: Annotated[bool, typer.Option("--force", help="Overwrite an existing report in --out.")] = False,
    exploratory: Annotated[
        Path | None,
        typer.Option(
            "--exploratory",
            help="A study (sweep file or folder of point folders) whose base is reported beside the headline as "
            "the exploratory verdicts, with its atlas and every variant's tests.",
        ),
    ] = None,
    world: Annotated[
        Path | None,
        typer.Option(
            "--world",
            help="The world study (docs/study/world.toml): its atlas, its registered views, gaps and tests.",
        ),
    ] = None,
    executor: ExecutorOpt = "local",
    scheduler: SchedulerOpt = None,
    quiet: Annotated[
        bool, typer.Option("--quiet", "-q", help="No progress on stderr (no bar, no stage lines).")
    ] = False,
) -> None:
    """Write the reproduction report: for each of the paper's result sentences, our figure, the claim's
    statistic and verdict (also under the other empty-subspace readings), its row of the claims atlas (with
    --group-by over a study), the runs' provenance, and with --exploratory and --world those studies.

    Markdown (figures beside it) and one self-contained HTML page; the same runs give the same bytes.

    Examples:
      sgim-repro report --dataset quick --out report/
      sgim-repro report --runs docs/study/confirm.toml --group-by variant \\
        --exploratory docs/study/paper.toml --world docs/study/world.toml \\
        --out docs/
    """
    from sgim_repro.paper_figures.report import write_report
    from sgim_repro.paper_figures.studies import build_extras

    from .progress import Stages

    refuse_overwrite([out / "reproduction.md", out / "reproduction.html", out / "reproduction_files"], force)
    t0 = time.perf_counter()
    stages = Stages("report", quiet)
    sel = _points(
        stages,
        runs=runs,
        dataset=dataset,
        protocol=protocol,
        seeds=seeds,
        group_by=group_by,
        cache=cache,
        executor=executor,
        jobs=jobs,
        scheduler=scheduler,
    )
    if dataset is not None:
        how = f"--dataset {dataset}"
    elif runs is not None:
        how = f"--runs {runs.as_posix()}" + (f" --group-by {group_by}" if group_by else "")
    else:
        how = f"--protocol {protocol}" + (f" --seeds {seeds}" if seeds else "")
    studies = {}
    for name, study in (("exploratory", exploratory), ("world", world)):
        if study is not None:
            how += f" --{name} {study.as_posix()}"
            studies[name] = (
                study.as_posix(),
                list(_points(stages, runs=study, group_by="variant", cache=cache).points),
            )
    command = f"sgim-repro report {how} --out {out.as_posix()} --force"
    sweeps = [p.as_posix() for p in (runs, exploratory, world) if p is not None and p.suffix == ".toml"]
    if sweeps:
        command = " && ".join(f"sgim-repro sweep run {f} --jobs 2" for f in sweeps) + f" && {command}"
    with stages.stage("building the studies' views"):
        extras = build_extras(
            list(sel.points), headline_source=how.split()[1] if runs is not None else how, say=stages.line, **studies
        )
    with stages.stage(f"writing the report into {out}"):
        written = write_report(list(sel.points), out, command, extras=extras)
    for p in written:
        typer.echo(f"wrote {p}")
    typer.echo(f"from {sel.source} in {time.perf_counter() - t0:.0f} s")


def _count(n: int, one: str, many: str) -> str:
    return f"{n} {one if n == 1 else many}"


cache_app = typer.Typer(help="The run cache of fresh figure runs.", no_args_is_help=True)


@cache_app.command("list")
def cache_list(cache: CacheOpt = None) -> None:
    """List cached runs, one per line on stdout: key, algorithm, seed, protocol (quick, paper, tiny, or custom:
    a sweep point, another world), config (the first 8 hex digits of its config hash, as in a run folder's
    name and `sgim-repro inspect`), size; a broken entry is one line saying what is wrong. The count is said
    on stderr.

    Only manifests are read: archives are checked when a figure uses them (a bad entry is then moved
    aside to .damaged/ and recomputed).

    Example: sgim-repro cache list --cache /scratch/sgim-runs
    """
    from sgim_repro.analysis.run_cache import DAMAGED, cache_root, list_cache, set_aside_entries

    rows = list_cache(cache)
    for r in rows:
        size = f"{r['bytes'] / 1e6:7.2f} MB"
        if r["problem"]:
            typer.echo(f"{r['key']}  broken: {r['problem']} ({size.strip()})")
        else:
            done = "" if r["complete"] else "  incomplete"
            config = (r["config_hash"] or "?")[:8]
            typer.echo(
                f"{r['key']}  {r['algorithm']!s:12s} seed {r['seed']!s:<3} {r['protocol'] or '?':7s} "
                f"config {config:8s} {size}{done}"
            )
    aside = len(set_aside_entries(cache))
    more = f"; {_count(aside, 'bad entry', 'bad entries')} set aside in {DAMAGED}/ (cache clear deletes them)"
    typer.echo(f"{len(rows)} cached runs in {cache_root(cache)}{more if aside else ''}", err=True)


@cache_app.command("clear")
def cache_clear(cache: CacheOpt = None) -> None:
    """Delete the cached runs, and the bad entries set aside in .damaged/.

    Only what is recognisably the cache's own is deleted (entry folders named by their key holding only
    events.mcap and manifest.json, and our dot-named temporaries); anything else is left and named. A
    folder that is not a run cache (no CACHEDIR.TAG of sgim-repro, no run entries) is refused (exit 2).

    Example: sgim-repro cache clear    # the default cache, $XDG_CACHE_HOME/sgim-repro/runs
    """
    from sgim_repro.analysis.run_cache import CacheError, cache_root, clear_cache

    root = cache_root(cache)
    if not root.exists() and not root.is_symlink():
        typer.echo(f"no run cache at {root}: nothing deleted")
        return
    try:
        res = clear_cache(cache)
    except CacheError as exc:
        fail(str(exc))
    extra = [_count(res.set_aside, "set-aside bad entry", "set-aside bad entries")] if res.set_aside else []
    extra += [_count(res.temporaries, "temporary", "temporaries")] if res.temporaries else []
    typer.echo(f"deleted {res.entries} cached runs" + "".join(f", {x}" for x in extra) + f" from {root}")
    if res.kept:
        names = ", ".join(res.kept[:5]) + (f" and {len(res.kept) - 5} more" if len(res.kept) > 5 else "")
        typer.echo(f"left {len(res.kept)} item(s) that are not cache entries untouched: {names}")
