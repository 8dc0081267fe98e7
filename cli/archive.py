"""``sgim-repro inspect`` and ``sgim-repro verify``: read and check a run's archive."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Annotated

import typer

from .common import EnvTrustOpt, TrustEnvOpt, fail

RunArg = Annotated[Path, typer.Argument(help="A run directory (holding events.mcap) or an .mcap archive.")]


def inspect_command(
    run: RunArg, as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False
) -> None:
    """Print a run's config, hashes, event counts and whether its archive is complete.

    Every message is checked against its schema; a damaged or foreign archive is one line and exit 2. The
    manifest beside the archive is summarised (a damaged one is named, and does not stop the inspection).

    Example: sgim-repro inspect runs/sgim-acts-s0
    """
    from sgim_repro.archive.columnar import RUN_FIELDS
    from sgim_repro.archive.reader import ArchiveError, read_archive
    from sgim_repro.archive.verify import archive_path, config_of, read_manifest

    path = archive_path(run)
    try:
        arc = read_archive(path)
        arc.check()  # every message against its schema: a foreign or damaged record is an error, not a table
        st = arc.started()
        cfg = config_of(arc)[0] if st else None
    except ArchiveError as exc:
        fail(str(exc))
    try:
        m, m_problem = read_manifest(path), None
    except ArchiveError as exc:
        m, m_problem = None, str(exc)
    blob = path.read_bytes()
    info = {
        "archive": str(path),
        "sha256": hashlib.sha256(blob).hexdigest(),
        "bytes": len(blob),
        "complete": arc.complete,
        "problem": arc.problem,
        **{k: getattr(st, k) if st else None for k in (*RUN_FIELDS, "schema_version", "config")},
        "environment": arc.metadata.get("environment") or ({"factory": cfg.env} if cfg is not None else None),
        "events": arc.counts(),
        "manifest": None if m is None else {k: m.get(k) for k in ("complete", "interrupted")},
        "manifest_problem": m_problem,
    }
    if as_json:
        typer.echo(json.dumps(info, indent=2, sort_keys=True))
        return
    for k in ("archive", "sha256", "bytes", "complete", *RUN_FIELDS):
        typer.echo(f"{k:16s} {info[k]}")
    if info["schema_version"] is not None:
        said = {
            1: "log_time = movement index (read as ns by MCAP tools)",
            2: "log_time = movement index x 1 ms",
            3: "log_time = movement index x 1 ms; float vectors packed: base64 float64 in byte planes",
            4: "as 3; movement fields named movements_before/after; the tables attached as Parquet",
        }.get(info["schema_version"], "unknown to this sgim-repro")
        typer.echo(f"{'schema':16s} {info['schema_version']} ({said}; docs/record.md)")
    env = info["environment"]
    if env is not None:
        extra = (
            ""
            if len(env) == 1
            else f" (version {env.get('version')}, module sha256 {env.get('module_sha256', '')[:12]})"
        )
        typer.echo(f"{'environment':16s} {env['factory']}{extra}")
    if arc.problem:
        typer.echo(f"{'problem':16s} {arc.problem}")
    typer.echo("events          " + ", ".join(f"{k} {v}" for k, v in info["events"].items()))
    if m_problem or m is not None:
        said = m_problem or ", ".join(f"{k} {v}" for k, v in info["manifest"].items() if v is not None)
        typer.echo(f"{'manifest':16s} {said}")
    if cfg is not None:
        from sgim_repro.config import to_commented_toml

        keep = world_sections(cfg)
        typer.echo(
            f"\n# resolved config: the sections the {cfg.env} world reads, and any field set away from its default "
            "(--json holds every field)\n" + to_commented_toml(cfg, keep)
        )


#: The fields of [world] that a world other than the tabletop arm reads (sgim_repro/env/world.py: reach_world,
#: factory_world); the tabletop arm reads them all (its teachers, oracle and benchmark).
WORLD_FIELDS_READ = {
    "reach": {"world_seed", "reach_benchmark_size"},
    "factory": {"world_seed", "benchmark_size", "random_benchmark_policies"},
}


def world_sections(cfg):
    """``keep(path)`` for the config of a run in ``cfg.env``: the fields that world reads (the tabletop arm: its
    [tabletop] and all of [world]; the reaching arm: [reach] and the [world] fields of its benchmark; an import
    path: env_options and the [world] fields of a benchmark), the learner's and the run's own, and every field
    set away from its default (a config differing there still says so)."""
    from sgim_repro.config import get_value
    from sgim_repro.experiment import RunConfig

    default = RunConfig()
    kind = cfg.env if cfg.env in ("tabletop", "reach") else "factory"

    def keep(path: str) -> bool:
        section, _, name = path.partition(".")
        if get_value(cfg, path) != get_value(default, path):
            return True
        if section == "world":
            return kind == "tabletop" or name in WORLD_FIELDS_READ[kind]
        if section in ("tabletop", "reach"):
            return section == kind
        if path == "env_options":
            return kind == "factory"
        return True

    return keep


def verify_command(
    run: RunArg,
    env: EnvTrustOpt = None,
    trust_env: TrustEnvOpt = False,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress report (bar or log lines).")] = False,
) -> None:
    """Re-run an archived run from its own config and seed; compare event by event and by sha256.

    Exit 0 when identical; otherwise prints the first differing event and the likely cause (code
    version, world data, platform fingerprint) and exits 1. The archive and its manifest are checked
    before the re-run, which shows its progress on stderr (bounded by the run's budget). A run whose world
    is an import path is re-run only when you name that world (--env) or pass --trust-env: an archive is
    data, and never makes sgim-repro import code (docs/reliability.md).

    Examples:
      sgim-repro verify runs/sgim-acts-s0
      sgim-repro verify runs/sagg-riac-s0-1a2b3c4d --env toy_env:make
    """
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    from sgim_repro.archive.reader import ArchiveError
    from sgim_repro.archive.verify import verify

    console = Console(stderr=True)
    bar = Progress(
        TextColumn("re-running"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        console=console,
        transient=True,
    )
    task = bar.add_task("verify", total=None)
    tenth = [1]

    def progress(done: int, total: int) -> None:
        if quiet:
            return
        if console.is_terminal:  # a bar, started once the re-run is under way (an error before it: one line)
            if not bar.live.is_started:
                bar.start()
            bar.update(task, completed=done, total=total)
        elif done * 10 >= tenth[0] * total:  # a log: one line per tenth of the budget
            typer.echo(f"verify: re-ran {done} of {total} movements", err=True)
            tenth[0] = done * 10 // total + 1

    try:
        res = verify(run, progress=progress, env=env, trust_env=trust_env)
    except ArchiveError as exc:
        fail(str(exc))
    finally:
        if bar.live.is_started:
            bar.stop()
    if res.identical:
        typer.echo(f"identical: {res.n_events} events, sha256 {res.archived_sha256}")
        return
    typer.echo(f"DIFFERENT: archived sha256 {res.archived_sha256}, re-run {res.rerun_sha256}")
    if res.first_difference:
        d = res.first_difference
        typer.echo(f"first differing event: #{d['index']} ({d['topic']})")
        typer.echo(f"  archived: {json.dumps(d['archived'], sort_keys=True)[:600]}")
        typer.echo(f"  re-run:   {json.dumps(d['rerun'], sort_keys=True)[:600]}")
    else:
        typer.echo(f"no event differs beyond what the causes below name ({res.n_events} events compared)")
    for c in res.causes or ["no difference in code version, world data or platform was found"]:
        typer.echo(f"likely cause: {c}")
    raise typer.Exit(1)
