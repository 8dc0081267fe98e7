"""``sgim-repro view``: a run's archive in the Rerun viewer."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Annotated

import typer

from .common import fail, refuse_overwrite


def view_command(
    run: Annotated[Path, typer.Argument(help="A run directory (holding events.mcap) or an .mcap archive.")],
    save: Annotated[
        Path | None, typer.Option("--save", help="Write the recording to this .rrd file instead of opening a viewer.")
    ] = None,
    serve: Annotated[bool, typer.Option("--serve", help="Serve the web viewer on loopback (until Ctrl-C).")] = False,
    trace: Annotated[
        str, typer.Option(help="Movements redrawn with arm and ball path: first (of each episode), all, none.")
    ] = "first",
    force: Annotated[bool, typer.Option("--force", help="Overwrite an existing --save file.")] = False,
) -> None:
    """Turn a run's archive into a Rerun recording with the default blueprint, and open it.

    The .rrd is a view regenerated from the archive (Rerun files promise no compatibility across
    versions); the archive stays the record. Without a display, use --save or --serve.

    Examples:
      sgim-repro view runs/sgim-acts-s0 --save sgim-acts-s0.rrd
      sgim-repro view runs/sgim-acts-s0 --serve
    """
    from sgim_repro.archive.reader import ArchiveError
    from sgim_repro.viewers.replay import replay

    if trace not in ("first", "all", "none"):
        fail(f"--trace must be first, all or none, got {trace!r}")
    if save is not None and serve:
        fail("choose one of --save and --serve")
    if save is not None and save.is_dir():
        fail(f"--save {save} is a folder; give the .rrd file to write")
    if save is not None and not save.parent.is_dir():
        what = "is not a folder" if save.parent.exists() else "does not exist"
        fail(f"--save {save}: its folder {save.parent} {what}")
    refuse_overwrite([save] if save is not None else [], force)
    mode = "save" if save is not None else "serve" if serve else "spawn"
    if mode == "spawn" and not os.environ.get("DISPLAY") and not os.environ.get("WAYLAND_DISPLAY"):
        fail("no display for the native viewer: use --save FILE.rrd or --serve")
    if save is not None and save.exists():
        save.unlink()
    try:
        n = replay(run, mode, save, trace=trace)
    except ArchiveError as exc:
        fail(str(exc))
    if mode == "save":
        typer.echo(f"wrote {save} ({n} events)")
    elif mode == "serve":
        from sgim_repro.viewers.rerun_sink import serve_until_interrupted

        typer.echo(f"replayed {n} events")
        serve_until_interrupted(typer.echo)
