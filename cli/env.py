"""``sgim-repro env``: check, draw and rebuild the world (arm, teachers, benchmark)."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Annotated

import typer

from sgim_repro.config import ConfigError

from .common import refuse_overwrite

app = typer.Typer(help="The environment: check its properties, draw it, rebuild the teachers.", no_args_is_help=True)


def _world(env_name: str):
    from sgim_repro.env.world import reach_world, tabletop_world

    if env_name == "tabletop":
        return tabletop_world(progress=lambda m: typer.echo(f"building the world: {m}", err=True))
    if env_name == "reach":
        return reach_world()
    raise typer.BadParameter(f"unknown environment {env_name!r}; expected tabletop or reach", param_hint="--env")


@app.command()
def check(
    as_json: Annotated[bool, typer.Option("--json", help="Print the measured properties as one JSON object.")] = False,
    no_subprocess: Annotated[
        bool, typer.Option("--no-subprocess", help="Skip the fresh-process determinism comparison.")
    ] = False,
) -> None:
    """Measure the tabletop world's required properties (spec §3-4) and exit non-zero naming any that fail.

    Reports random throw/place shares, determinism (this process and a fresh one), smoothness, the
    teachers' replay errors, the benchmark and movements per second (speed is reported, never a failure).

    Example: sgim-repro env check --json
    """
    from sgim_repro.env.check import check_tabletop

    world = _world("tabletop")
    rep = check_tabletop(world, subprocess_check=not no_subprocess)
    if as_json:
        typer.echo(json.dumps({**rep.values, "ok": rep.ok, "failures": rep.failures}, indent=2, sort_keys=True))
    else:
        for k, v in rep.values.items():
            if k == "platform":
                continue
            typer.echo(f"{k:40s} {v:.4g}" if isinstance(v, float) else f"{k:40s} {v}")
        typer.echo("platform: " + ", ".join(f"{k}={v}" for k, v in rep.values["platform"].items()))
        for name, why in rep.failures.items():
            typer.echo(f"FAILED {name}: {why}", err=True)
        typer.echo("all properties hold" if rep.ok else f"{len(rep.failures)} propert(y/ies) failed", err=not rep.ok)
    raise typer.Exit(0 if rep.ok else 1)


@app.command()
def show(
    out: Annotated[Path, typer.Option("--out", help="Folder for world.png and world.svg.")] = Path("."),
    samples: Annotated[int, typer.Option(min=0, max=50, help="Sample movements drawn with the ball's path.")] = 6,
    seed: Annotated[int, typer.Option(min=0, help="Seed of the sample movements.")] = 0,
    force: Annotated[bool, typer.Option("--force", help="Overwrite existing images.")] = False,
) -> None:
    """Draw the set-up: the arm, sample movements with the ball's path, the reachable throw and place regions,
    the three teachers' demonstrated outcomes and the benchmark points (PNG and SVG).

    Example: sgim-repro env show --out figures/
    """
    from sgim_repro.viewers.world_plot import save_world_figure

    refuse_overwrite([out / "world.png", out / "world.svg"], force)
    world = _world("tabletop")
    paths = save_world_figure(world, out, samples=samples, seed=seed)
    for p in paths:
        typer.echo(f"wrote {p}")


@app.command()
def build(
    out: Annotated[
        Path | None, typer.Option("--out", help="Also write the world data here (JSON); without it nothing is written.")
    ] = None,
    world_seed: Annotated[int, typer.Option(min=0, help="World seed (teachers' sets and benchmark).")] = 0,
    force: Annotated[bool, typer.Option("--force", help="Overwrite an existing --out file.")] = False,
) -> None:
    """Rebuild the teachers' demonstration sets and the benchmark with the oracle, and report the time.

    The default world ships with the package; this rebuilds it (or one for another world seed) and says
    whether it matches the shipped data.

    Example: sgim-repro env build --world-seed 3 --out world-3.json
    """
    from sgim_repro.env.tabletop import TabletopConfig
    from sgim_repro.env.world import (
        WorldConfig,
        packaged_world_file,
        tabletop_world_data,
        tabletop_world_key,
        write_json_atomic,
    )

    refuse_overwrite([out] if out is not None else [], force)
    try:
        wcfg = WorldConfig(world_seed=world_seed)
    except ConfigError as exc:
        raise typer.BadParameter(str(exc)) from None
    tcfg = TabletopConfig()
    t0 = time.perf_counter()
    data = tabletop_world_data(tcfg, wcfg, rebuild=True, progress=typer.echo)
    typer.echo(f"built in {time.perf_counter() - t0:.1f} s; key {data['key']}, data hash {data['data_hash']}")
    shipped = packaged_world_file(tabletop_world_key(tcfg, wcfg))
    if shipped is not None:
        same = json.loads(shipped.read_text())["data_hash"] == data["data_hash"]
        typer.echo("identical to the shipped data" if same else "DIFFERS from the shipped data")
    if out is not None:
        write_json_atomic(out, data)
        typer.echo(f"wrote {out}")
