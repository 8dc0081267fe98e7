"""``sgim-repro inspect`` and ``sgim-repro verify``: read and check a run's archive."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Annotated

import typer

from .common import fail

RunArg = Annotated[Path, typer.Argument(help="A run directory (holding events.mcap) or an .mcap archive.")]


def inspect_command(
    run: RunArg, as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False
) -> None:
    """Print a run's config, hashes, event counts and whether its archive is complete.

    Example: sgim-repro inspect runs/sgim-acts-s0
    """
    from sgim_repro.archive.reader import ArchiveError, read_archive
    from sgim_repro.archive.tables import RUN_FIELDS
    from sgim_repro.archive.verify import archive_path

    path = archive_path(run)
    try:
        arc = read_archive(path)
    except ArchiveError as exc:
        fail(str(exc))
    st = arc.started()
    info = {
        "archive": str(path),
        "sha256": hashlib.sha256(path.read_bytes()).hexdigest(),
        "bytes": path.stat().st_size,
        "complete": arc.complete,
        "problem": arc.problem,
        **{k: getattr(st, k) if st else None for k in (*RUN_FIELDS, "schema_version", "config")},
        "events": arc.counts(),
    }
    if as_json:
        typer.echo(json.dumps(info, indent=2, sort_keys=True))
        return
    for k in ("archive", "sha256", "bytes", "complete", *RUN_FIELDS):
        typer.echo(f"{k:16s} {info[k]}")
    if arc.problem:
        typer.echo(f"{'problem':16s} {arc.problem}")
    typer.echo("events          " + ", ".join(f"{k} {v}" for k, v in info["events"].items()))
    if st:
        from sgim_repro.archive.verify import config_of
        from sgim_repro.config import to_commented_toml

        typer.echo("\n# resolved config\n" + to_commented_toml(config_of(arc)[0]))


def verify_command(run: RunArg) -> None:
    """Re-run an archived run from its own config and seed; compare event by event and by sha256.

    Exit 0 when identical; otherwise prints the first differing event and the likely cause (code
    version, world data, platform fingerprint) and exits 1.

    Example: sgim-repro verify runs/sgim-acts-s0
    """
    from sgim_repro.archive.reader import ArchiveError
    from sgim_repro.archive.verify import verify

    try:
        res = verify(run)
    except ArchiveError as exc:
        fail(str(exc))
    if res.identical:
        typer.echo(f"identical: {res.n_events} events, sha256 {res.archived_sha256}")
        return
    typer.echo(f"DIFFERENT: archived sha256 {res.archived_sha256}, re-run {res.rerun_sha256}")
    if res.first_difference:
        d = res.first_difference
        typer.echo(f"first differing event: #{d['index']} ({d['topic']})")
        typer.echo(f"  archived: {json.dumps(d['archived'], sort_keys=True)[:600]}")
        typer.echo(f"  re-run:   {json.dumps(d['rerun'], sort_keys=True)[:600]}")
    for c in res.causes or ["no difference in code version, world data or platform was found"]:
        typer.echo(f"likely cause: {c}")
    raise typer.Exit(1)
