"""``sgim-repro sweep``: grids of algorithms x seeds x config overrides, on local processes or Dask."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Annotated

import typer

from .common import fail
from .figures import CacheOpt, ExecutorOpt, JobsOpt, SchedulerOpt
from .progress import Stages

app = typer.Typer(help="Sweeps: ablation grids, resumable, on local processes or a Dask cluster.", no_args_is_help=True)
SweepArg = Annotated[
    Path,
    typer.Argument(help="The sweep file (TOML: algorithms, seeds, protocol, \\[set], \\[grid] or \\[\\[variant]])."),
]


def _load(path: Path):
    from sgim_repro.analysis.sweep import SweepError, load_sweep

    try:
        return load_sweep(path)
    except SweepError as exc:
        fail(str(exc))


@app.command("run")
def run(
    sweep_file: SweepArg,
    executor: ExecutorOpt = "local",
    scheduler: SchedulerOpt = None,
    jobs: JobsOpt = None,  # type: ignore[assignment]
    cache: CacheOpt = None,
    out: Annotated[
        Path | None, typer.Option("--out", help="Also copy the runs to OUT/<grid point>/<algorithm>-s<seed>/.")
    ] = None,
    quiet: Annotated[
        bool, typer.Option("--quiet", "-q", help="No progress on stderr (no bar, no stage lines).")
    ] = False,
) -> None:
    """Run every (grid point, algorithm, seed) of a sweep that is not in the run cache yet.

    Everything is validated before the first run; rerunning a finished sweep starts no run.

    Examples:
      sgim-repro sweep run window.toml --jobs 2
      sgim-repro sweep run window.toml --executor dask \\
        --scheduler tcp://10.0.0.5:8786
    """
    from sgim_repro.analysis.run_cache import RunSelectionError
    from sgim_repro.analysis.selection import copy_runs, run_sweep
    from sgim_repro.analysis.sweep import status

    sweep = _load(sweep_file)
    done, total, _ = status(sweep, cache)
    typer.echo(
        f"{sweep.name}: {len(sweep.points)} points, {len(sweep.algorithms)} algorithms, {len(sweep.seeds)} seeds: {total} runs, {done} already done"
    )
    t0 = time.perf_counter()
    try:
        stages = Stages("sweep run", quiet or done == total)
        with stages.stage(f"making the {total - done} missing runs of {total}", total=total) as update:
            res = run_sweep(
                sweep,
                cache=cache,
                executor=executor,
                jobs=jobs,
                scheduler=scheduler,
                progress=update,
                records=out is not None,
            )
    except RunSelectionError as exc:
        fail(str(exc))
    typer.echo(f"{res.made} runs made in {time.perf_counter() - t0:.0f} s; {res.total} of {res.total} done")
    if out is not None:
        from sgim_repro.analysis.sweep import SweepError

        try:
            n = len(copy_runs(res, out))
        except (SweepError, OSError) as exc:
            fail(f"copying the runs to {out}: {exc}")
        typer.echo(f"runs copied to {out} ({n} new, {res.total - n} there already)")


@app.command("status")
def status_command(sweep_file: SweepArg, cache: CacheOpt = None) -> None:
    """Say how many runs of a sweep are done, and which are missing (in the run cache).

    Example: sgim-repro sweep status docs/study/paper.toml
    """
    from sgim_repro.analysis.sweep import status

    sweep = _load(sweep_file)
    done, total, missing = status(sweep, cache)
    typer.echo(f"{sweep.name}: {done} of {total} runs done")
    for label, a, s in missing[:20]:
        typer.echo(f"  missing: {label} {a} seed {s}")
    if len(missing) > 20:
        typer.echo(f"  ... and {len(missing) - 20} more")
