"""``sgim-repro view``: runs' archives in the Rerun viewer."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Annotated, Literal

import typer

from .common import (
    AnimateOpt,
    BindOpt,
    EnvTrustOpt,
    PortOpt,
    TrustEnvOpt,
    WebPortOpt,
    fail,
    refuse_overwrite,
    writable_folder,
)


def view_command(
    runs: Annotated[
        list[Path],
        typer.Argument(
            help="Run directories (holding events.mcap) or .mcap archives; several are compared.",
            show_default=False,
            metavar="RUN",
        ),
    ],
    save: Annotated[
        Path | None, typer.Option("--save", help="Write the recording to this .rrd file instead of opening a viewer.")
    ] = None,
    out: Annotated[
        Path | None,
        typer.Option(
            "--out", help="Write the recording into this folder as recording.rrd (the name run --viewer save gives it)."
        ),
    ] = None,
    serve: Annotated[
        bool, typer.Option("--serve", help="Serve the web viewer (loopback unless --bind) until Ctrl-C or SIGTERM.")
    ] = False,
    port: PortOpt = 9876,
    web_port: WebPortOpt = 9090,
    bind: BindOpt = "127.0.0.1",
    connect: Annotated[
        str | None,
        typer.Option(
            "--connect",
            help="Send to a viewer or server already running: rerun+http://HOST:PORT/proxy, HOST:PORT or PORT.",
        ),
    ] = None,
    trace: Annotated[
        Literal["sampled", "first", "all", "none"],
        typer.Option(
            help="Movements redrawn with arm and ball path on the table: sampled (an episode's first, one every "
            "50 movements at most), first (of each episode), all, none."
        ),
    ] = "sampled",
    animate: AnimateOpt = "auto",
    timeline: Annotated[
        Literal["movement", "animation"],
        typer.Option(help="The timeline the viewer opens on: movement, or animation (paused at its start)."),
    ] = "movement",
    force: Annotated[bool, typer.Option("--force", help="Overwrite an existing recording (--save or --out).")] = False,
    env: EnvTrustOpt = None,
    trust_env: TrustEnvOpt = False,
) -> None:
    """Turn runs' archives into a Rerun recording with the default blueprint, and open it.

    One run: its table, curves over the whole run, interest heat map, regions, choices and chosen episodes
    animated (choose the 'animation' timeline). Several runs: one recording, a tab comparing their curves,
    tables and choices side by side, and a tab per run. The .rrd is a view regenerated from the archives
    (Rerun files promise no compatibility across versions); the same archives give the same recording.
    Without a display, use --save, --out, --serve or --connect. A run whose world is an import path is drawn
    only when you name that world (--env) or pass --trust-env: an archive never makes sgim-repro import code.

    Examples:
      sgim-repro view runs/sgim-acts-s0 --save sgim-acts-s0.rrd
      sgim-repro view runs/sgim-acts-s0 --out runs/sgim-acts-s0   # recording.rrd
      sgim-repro view runs/sgim-acts-s0 --serve --port 9876 --web-port 9090
      sgim-repro view runs/sgim-acts-s0 runs/sagg-riac-s0 --serve
      sgim-repro view runs/sgim-acts-s0 --animate 508 --timeline animation --serve
      sgim-repro view runs/sgim-acts-s0 --connect 9876
    """
    from sgim_repro.archive.reader import ArchiveError
    from sgim_repro.viewers.animation import parse_episodes
    from sgim_repro.viewers.replay import show_runs
    from sgim_repro.viewers.serve import ServeError, serve_until_interrupted

    try:
        parse_episodes(animate)
    except ValueError as exc:
        fail(f"--animate: {exc}")
    mode, save = _destination(save, out, serve, connect, force)
    for r in runs:
        if not r.exists():
            fail(f"{r} does not exist (give a run directory or its events.mcap)")
    if out is not None:
        writable_folder(out, "--out")
    options = {"trace": trace, "animate": animate, "timeline": timeline, "env": env, "trust_env": trust_env}
    try:
        shown = show_runs(runs, mode, save, bind=bind, port=port, web_port=web_port, connect=connect, **options)
    except (ArchiveError, ServeError) as exc:
        fail(str(exc))
    for arc in shown.incomplete:
        typer.echo(
            f"note: {arc.path} is incomplete ({arc.problem}): the recording holds its {arc.n_events} events", err=True
        )
    what = f"{len(runs)} runs" if len(runs) > 1 else "1 run"
    if mode == "save":
        typer.echo(f"wrote {save} ({what}, {shown.events} events)")
    elif mode == "connect":
        typer.echo(f"sent {what} ({shown.events} events) to {shown.url}")
    elif mode == "serve":
        typer.echo(f"replayed {what} ({shown.events} events)")
        serve_until_interrupted(typer.echo, shown.server)


def _destination(save: Path | None, out: Path | None, serve: bool, connect: str | None, force: bool):
    """(mode, .rrd file) of the options that say where the recording goes: ``save``, ``serve``, ``connect``, or
    ``spawn`` (a native viewer; none of them given); fails on a bad combination, or on a file not to replace."""
    given = {"--save": save is not None, "--out": out is not None, "--serve": serve, "--connect": connect is not None}
    chosen = [name for name, on in given.items() if on]
    if len(chosen) > 1:
        fail(f"choose one of --save, --out, --serve and --connect (got {' and '.join(chosen)})")
    if out is not None:
        if out.exists() and not out.is_dir():
            fail(f"--out {out} is a file: --out is the folder to write recording.rrd into (--save names a file)")
        save = out / "recording.rrd"
    if save is not None and save.is_dir():
        fail(f"--save {save} is a folder; give the .rrd file to write")
    if save is not None and out is None and not save.parent.is_dir():
        what = "is not a folder" if save.parent.exists() else "does not exist"
        fail(f"--save {save}: its folder {save.parent} {what}")
    refuse_overwrite([save] if save is not None else [], force)
    mode = "save" if save is not None else "serve" if serve else "connect" if connect is not None else "spawn"
    if mode == "spawn" and not os.environ.get("DISPLAY") and not os.environ.get("WAYLAND_DISPLAY"):
        fail("no display for the native viewer: use --save FILE.rrd, --out DIR, --serve or --connect")
    return mode, save
