"""``sgim-repro env``: check any environment; draw and rebuild the tabletop world (arm, teachers, benchmark)."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Annotated

import typer

from sgim_repro.config import ConfigError

from .common import build_config, complete_world, fail, refuse_overwrite, writable_folder

app = typer.Typer(help="The environment: check its properties, draw it, rebuild the teachers.", no_args_is_help=True)


def _tabletop_only(command: str, env_name: str) -> None:
    """Refuse another environment for the commands that draw or rebuild the tabletop world (exit 2)."""
    if env_name != "tabletop":
        fail(
            f"`env {command}` is for the tabletop arm only (got --env {env_name}); "
            f"`sgim-repro env check --env {env_name}` checks any environment"
        )


_ENV_HELP = (
    "Environment: tabletop, reach, or an import path MODULE:FACTORY (e.g. toy_env:make, from the current folder)."
)


@app.command()
def check(
    env: Annotated[
        str | None,
        typer.Option("--env", help=_ENV_HELP + " Default: the config's (tabletop).", autocompletion=complete_world),
    ] = None,
    config: Annotated[
        Path | None,
        typer.Option("--config", help="A TOML config file (its env, env_options and tabletop or reach tables)."),
    ] = None,
    set_: Annotated[
        list[str],
        typer.Option("--set", help="Override a config field: --set 'env_options={l1=0.7}', --set reach.noise=0."),
    ] = [],  # noqa: B006 (typer reads the default; it is never mutated)
    as_json: Annotated[
        bool, typer.Option("--json", help="Print the checks and measured values as one JSON object.")
    ] = False,
    no_subprocess: Annotated[
        bool, typer.Option("--no-subprocess", help="Skip the fresh-process determinism comparisons.")
    ] = False,
) -> None:
    """Check an environment against the Environment contract and exit non-zero naming what fails.

    Any environment (the generic checks, in the spirit of Gymnasium's env checker): the protocol's
    attributes; bad policies (wrong shape, NaN, inf, outside [-1, 1]) refused with a ValueError, the
    corners accepted; the outcomes' types, dimensions, numbers and info; the share of random policies
    inside each type's bounds; determinism in this process and in a fresh one (a deterministic
    environment), or the seeding contract and the measured noise (a noisy one); the trace; the teachers'
    answers; movements per second (reported, never a failure). The tabletop arm then runs its own
    section (spec §3-4): throw/place shares, determinism, smoothness, the slide, the teachers' replay
    errors, the benchmark.

    One line per check: ok, warn (not a failure) or FAIL with its reason. Exit 0 when nothing fails, 1 when
    a check fails, 2 when the environment cannot be built.

    Examples:
      sgim-repro env check --json
      sgim-repro env check --env reach --set reach.noise=0
      sgim-repro env check --env toy_env:make --set 'env_options={l1=0.7, l2=0.3}'
    """
    from sgim_repro.env.env_check import check_env
    from sgim_repro.env.factory import EnvError

    cfg = build_config(None, config, set_, env=env)
    try:
        result = check_env(
            cfg,
            subprocess_check=not no_subprocess,
            progress=lambda m: typer.echo(f"building the world: {m}", err=True),
        )
    except (EnvError, ConfigError) as exc:
        fail(str(exc).replace("\n", " "))
    if as_json:
        typer.echo(json.dumps(result.as_json(), indent=2, sort_keys=True, default=repr))
    else:
        section = None
        for line in result.lines:
            if line.section != section:
                section = line.section
                typer.echo(f"[{section}] {result.env}" if section == "contract" else f"[{section}]")
            typer.echo(f"{line.status:4s}  {line.name:32s} {line.detail}")
        typer.echo("platform: " + ", ".join(f"{k}={v}" for k, v in result.as_json()["platform"].items()))
        n_warn, n_fail = len(result.warnings), len(result.failures)
        summary = f"{result.env}: {len(result.lines) - n_warn - n_fail} ok, {n_warn} warning(s), {n_fail} failure(s)"
        if n_fail:
            summary += " (" + ", ".join(result.failures) + ")"
        typer.echo(summary, err=not result.ok)
    raise typer.Exit(0 if result.ok else 1)


@app.command()
def show(
    out: Annotated[Path, typer.Option("--out", help="Folder for world.png and world.svg.")] = Path("."),
    samples: Annotated[int, typer.Option(min=0, max=50, help="Sample movements drawn with the ball's path.")] = 6,
    seed: Annotated[int, typer.Option(min=0, help="Seed of the sample movements.")] = 0,
    force: Annotated[bool, typer.Option("--force", help="Overwrite existing images.")] = False,
    env: Annotated[
        str, typer.Option("--env", help="The tabletop arm only (the other environments have no picture).")
    ] = "tabletop",
) -> None:
    """Draw the set-up: the arm, sample movements with the ball's path, the reachable throw and place regions,
    the three teachers' demonstrated outcomes and the benchmark points (PNG and SVG).

    Example: sgim-repro env show --out figures/
    """
    from sgim_repro.env.world import tabletop_world
    from sgim_repro.viewers.world_plot import save_world_figure

    _tabletop_only("show", env)
    refuse_overwrite([out / "world.png", out / "world.svg"], force)
    world = tabletop_world(progress=lambda m: typer.echo(f"building the world: {m}", err=True))
    paths = save_world_figure(world, out, samples=samples, seed=seed)
    for p in paths:
        typer.echo(f"wrote {p}")


@app.command()
def build(
    out: Annotated[
        Path | None,
        typer.Option(
            "--out",
            help="Also write the world data into this folder, as world-<key>.json (the shipped file's name); "
            "without it nothing is written. The old form --out FILE.json still writes that file (deprecated).",
        ),
    ] = None,
    world_seed: Annotated[int, typer.Option(min=0, help="World seed (teachers' sets and benchmark).")] = 0,
    force: Annotated[bool, typer.Option("--force", help="Overwrite an existing world file in --out.")] = False,
    env: Annotated[
        str, typer.Option("--env", help="The tabletop arm only (the only one with an oracle).")
    ] = "tabletop",
) -> None:
    """Rebuild the teachers' demonstration sets and the benchmark with the oracle, and report the time.

    The default world ships with the package; this rebuilds it (or one for another world seed) and says
    whether it matches the shipped data.

    Example: sgim-repro env build --world-seed 3 --out world/    # world/world-<key>.json
    """
    from sgim_repro.env.tabletop import TabletopConfig
    from sgim_repro.env.world import (
        WorldConfig,
        packaged_world_file,
        tabletop_world_data,
        tabletop_world_key,
        write_json_atomic,
    )

    _tabletop_only("build", env)
    try:
        wcfg = WorldConfig(world_seed=world_seed)
    except ConfigError as exc:
        raise typer.BadParameter(str(exc)) from None
    tcfg = TabletopConfig()
    target, old_form = None, False
    if out is not None:
        old_form = out.suffix == ".json" or (out.exists() and not out.is_dir())  # --out FILE: the old form
        target = out if old_form else out / f"world-{tabletop_world_key(tcfg, wcfg)}.json"
    refuse_overwrite([target] if target is not None else [], force)
    if target is not None and not old_form:
        writable_folder(out, "--out")
    t0 = time.perf_counter()
    data = tabletop_world_data(tcfg, wcfg, rebuild=True, progress=lambda m: typer.echo(m, err=True))
    typer.echo(f"built in {time.perf_counter() - t0:.1f} s; key {data['key']}, data hash {data['data_hash']}")
    shipped = packaged_world_file(tabletop_world_key(tcfg, wcfg))
    if shipped is not None:
        same = json.loads(shipped.read_text())["data_hash"] == data["data_hash"]
        typer.echo("identical to the shipped data" if same else "DIFFERS from the shipped data")
    if target is not None:
        if old_form:
            typer.echo(
                f"note: --out {out} names the file itself, a deprecated form: --out is now the folder to write "
                f"into (--out {out.parent} writes {out.parent / 'world-<key>.json'})",
                err=True,
            )
        write_json_atomic(target, data)
        typer.echo(f"wrote {target}")
