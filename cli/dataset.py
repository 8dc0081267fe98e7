"""``sgim-repro dataset``: build, list, describe and fetch published datasets of runs."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Literal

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
    out: Annotated[
        Path,
        typer.Option(
            help="The folder to write into: OUT/NAME-VERSION.tar (or the folder OUT/NAME-VERSION/ with --format "
            "folder). The old form --out FILE.tar still writes that file, with a deprecation note."
        ),
    ],
    format_: Annotated[
        Literal["tar", "folder"],
        typer.Option("--format", help="tar: one file to publish; folder: the dataset unpacked."),
    ] = "tar",
    description: Annotated[str, typer.Option(help="One line saying what the runs are.")] = "",
    licence: Annotated[
        str | None,
        typer.Option(
            "--license",
            "--licence",
            help="The licence of the data, e.g. CC-BY-4.0 (an SPDX id), written into the dataset and its registry "
            "entry; without it the dataset names no licence.",
        ),
    ] = None,
    force: Annotated[
        bool, typer.Option("--force", help="Overwrite the dataset of that name and version in --out.")
    ] = False,
) -> None:
    """Build a dataset from complete runs (deterministic: the same runs give the same bytes); for a .tar,
    print on stdout the whole registry file that publishes it.

    The registry file is {"datasets": [ENTRY]}: save it (stdout only holds it; messages go to stderr) and
    name it in $SGIM_REPRO_REGISTRY (paths separated by ":"). Its first URL is the .tar on this machine, the
    second a placeholder: put where you publish the .tar. A file holding only the entry, or a list of
    entries, is refused with a one-line error naming the file and the expected shape.

    Example:

      sgim-repro dataset build runs/ --name my-runs --version 1 \\
        --out datasets/ > my-registry.json

      SGIM_REPRO_REGISTRY=$PWD/my-registry.json sgim-repro dataset fetch my-runs
    """
    from sgim_repro.datasets import DatasetError
    from sgim_repro.datasets import build as build_dataset
    from sgim_repro.datasets.schema import check_name, check_version

    try:
        stem = f"{check_name(name, 'dataset name')}-{check_version(version, 'dataset version')}"
    except DatasetError as exc:
        fail(str(exc))
    old_form = out.suffix == ".tar"  # --out FILE.tar: the file itself, as before
    if old_form:
        target = out
    elif out.exists() and not out.is_dir():
        fail(f"--out {out} is a file: --out is the folder to write into ({stem}.tar or {stem}/ inside it)")
    else:
        target = out / (stem if format_ == "folder" else f"{stem}.tar")
    refuse_overwrite([target], force)
    made = [] if old_form else [d for d in (out, *out.parents) if not d.exists()]
    try:
        if made:
            out.mkdir(parents=True)
        p = build_dataset(
            list(runs), name=name, version=version, out=target, description=description, licence=licence, force=force
        )
    except DatasetError as exc:
        _remove_empty(made)
        fail(str(exc))
    except BaseException:
        _remove_empty(made)
        raise
    if old_form:
        typer.echo(
            f"note: --out {out} names the .tar itself, a deprecated form: --out is now the folder to write into "
            f"(--out {out.parent} writes {out.parent / (stem + '.tar')})",
            err=True,
        )
    typer.echo(f"wrote {p}", err=True)
    if p.suffix == ".tar":
        from sgim_repro.datasets.registry import entry_for_tar

        try:
            urls = [str(p.resolve()), "https://YOUR-HOST/" + p.name]
            entry = entry_for_tar(p, name=name, version=version, urls=urls, description=description)
        except DatasetError as exc:
            fail(str(exc))
        typer.echo(
            "the registry file for it follows on stdout: save it (e.g. > registry.json) and name it in "
            "$SGIM_REPRO_REGISTRY; its first URL is the .tar on this machine, the second a placeholder: "
            "put where you publish the .tar",
            err=True,
        )
        typer.echo(json.dumps({"datasets": [entry]}, indent=2, sort_keys=True))


def _remove_empty(folders: list[Path]) -> None:
    """Remove the folders this command created (innermost first), if still empty: a failed build leaves none."""
    for d in folders:
        try:
            d.rmdir()
        except OSError:
            return


@app.command("list")
def list_() -> None:
    """List the datasets of the registry: NAME@VERSION, size and description, one per line.

    The registry is the one shipped with the package, then the files named in $SGIM_REPRO_REGISTRY.

    Example: SGIM_REPRO_REGISTRY=$PWD/my-registry.json sgim-repro dataset list
    """
    from sgim_repro.datasets import DatasetError, registry

    try:
        entries = registry()
    except DatasetError as exc:
        fail(str(exc))
    rows = [(f"{e['name']}@{e['version']}", f"{e['bytes'] / 1e6:.1f} MB", e.get("description", "")) for e in entries]
    widths = [max((len(r[i]) for r in rows), default=0) for i in range(2)]
    for spec, size, description in rows:
        typer.echo(f"{spec:<{widths[0]}}  {size:>{widths[1]}}  {description}".rstrip())


@app.command()
def info(spec: Annotated[str, typer.Argument(help="NAME or NAME@VERSION.")]) -> None:
    """Show a dataset's registry entry (JSON): sha256, size, URLs, licence, description.

    Example: sgim-repro dataset info quick@1
    """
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
