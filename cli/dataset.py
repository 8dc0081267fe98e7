"""``sgim-repro dataset``: build, list, describe and fetch published datasets of runs."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from .common import fail, refuse_overwrite

app = typer.Typer(
    help="Published datasets: archived runs with a verified index, loadable into polars.", no_args_is_help=True
)


@app.command()
def build(
    runs: Annotated[list[Path], typer.Argument(help="Run directories, or folders of them.")],
    name: Annotated[str, typer.Option(help="Dataset name.")],
    version: Annotated[str, typer.Option(help="Dataset version.")],
    out: Annotated[Path, typer.Option(help="A .tar file (one file) or a folder.")],
    description: Annotated[str, typer.Option(help="One line saying what the runs are.")] = "",
    licence: Annotated[str, typer.Option(help="Licence of the data.")] = "CC-BY-4.0",
    force: Annotated[bool, typer.Option("--force", help="Overwrite --out.")] = False,
) -> None:
    """Build a dataset from complete runs (deterministic: the same runs give the same bytes) and print
    a registry file for it.

    Example: sgim-repro dataset build runs/ --name my-ablation --version 1 --out my-ablation-1.tar
    """
    from sgim_repro.datasets import DatasetError
    from sgim_repro.datasets import build as build_dataset

    refuse_overwrite([out], force)
    try:
        p = build_dataset(
            list(runs), name=name, version=version, out=out, description=description, licence=licence, force=force
        )
        typer.echo(f"wrote {p}")
        if p.suffix == ".tar":
            from sgim_repro.datasets.registry import entry_for_tar

            entry = entry_for_tar(p, name=name, version=version, urls=["https://YOUR-HOST/" + p.name])
            typer.echo("a registry file for it (save it, put your URL in, and name it in $SGIM_REPRO_REGISTRY):")
            typer.echo(json.dumps({"datasets": [entry]}, indent=2, sort_keys=True))
    except DatasetError as exc:
        fail(str(exc))


@app.command("list")
def list_() -> None:
    """List the datasets of the registry."""
    from sgim_repro.datasets import DatasetError, registry

    try:
        entries = registry()
    except DatasetError as exc:
        fail(str(exc))
    for e in entries:
        spec = f"{e['name']}@{e['version']}"
        typer.echo(f"{spec:20s} {e['bytes'] / 1e6:8.1f} MB  {e.get('description', '')}")


@app.command()
def info(spec: Annotated[str, typer.Argument(help="NAME or NAME@VERSION.")]) -> None:
    """Show a dataset's registry entry."""
    from sgim_repro.datasets import DatasetError, resolve

    try:
        typer.echo(json.dumps(resolve(spec), indent=2, sort_keys=True))
    except DatasetError as exc:
        fail(str(exc))


@app.command()
def fetch(spec: Annotated[str, typer.Argument(help="NAME or NAME@VERSION.")]) -> None:
    """Download (or unpack) a dataset into the user cache, verifying its sha256 before use.

    Example: sgim-repro dataset fetch quick
    """
    from sgim_repro.datasets import DatasetError
    from sgim_repro.datasets import fetch as fetch_dataset

    try:
        folder = fetch_dataset(spec, progress=True)
    except DatasetError as exc:
        fail(str(exc))
    typer.echo(f"{spec}: {folder}")
