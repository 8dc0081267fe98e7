"""``sgim-repro run``: run algorithms for seeds, record each run, print a summary."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Literal

import typer

from sgim_repro.config import MAX_MOVEMENTS
from sgim_repro.learner.algorithms import listing

from .common import (
    AnimateOpt,
    BindOpt,
    ConfigOpt,
    Interrupted,
    PortOpt,
    SetOpt,
    WebPortOpt,
    build_config,
    check_signals,
    complete_algorithm,
    complete_world,
    deferred_signals,
    fail,
    refuse_overwrite,
    writable_folder,
)
from .progress import Stages

ALGOS = listing()  # random, sagg-riac, mimicry-1..3, emulation-1..3, sgim-acts (the paper's nine), sgim-d


def run_command(
    algorithm: Annotated[
        list[str] | None,
        typer.Option(
            "--algorithm",
            "-a",
            help=f"Algorithm(s): {ALGOS}. Repeat for several. Default: the config's (sgim-acts).",
            autocompletion=complete_algorithm,
        ),
    ] = None,
    seeds: Annotated[str, typer.Option(help="Run seeds: 0-9 or 0,3,5 (at most 10,000).")] = "0",
    movements: Annotated[
        int | None,
        typer.Option(min=1, help=f"Movement budget per run (default: the config's, 10000; at most {MAX_MOVEMENTS:_})."),
    ] = None,
    env: Annotated[
        str | None,
        typer.Option(
            help="Environment: tabletop, reach, or an import path MODULE:FACTORY (e.g. toy_env:make; "
            "docs/extending.md). Default: the config's (tabletop).",
            autocompletion=complete_world,
        ),
    ] = None,
    config: ConfigOpt = None,
    set_: SetOpt = [],  # noqa: B006
    out: Annotated[
        Path,
        typer.Option(
            help="The folder to write into: one run directory per run, named as said above (<algorithm>-s<seed>, "
            "and -<hash8> when the config is not the default)."
        ),
    ] = Path("runs"),
    force: Annotated[bool, typer.Option("--force", help="Overwrite existing run directories.")] = False,
    viewer: Annotated[
        Literal["none", "save", "spawn", "serve"],
        typer.Option(help="Rerun view while running: none, save (<run dir>/recording.rrd), spawn, serve."),
    ] = "none",
    port: PortOpt = 9876,
    web_port: WebPortOpt = 9090,
    bind: BindOpt = "127.0.0.1",
    animate: AnimateOpt = "auto",
    quiet: Annotated[
        bool, typer.Option("--quiet", "-q", help="No progress on stderr (no bar, no stage lines).")
    ] = False,
) -> None:
    """Run one or more algorithms for each seed and record every event of each run.

    Each run goes to OUT/<algorithm>-s<seed>/ when its config is the algorithm's default, else to
    OUT/<algorithm>-s<seed>-<hash8>/, hash8 the first 8 hex digits of its config hash (the seed excluded;
    `sgim-repro inspect` shows it): so --env, --movements, --set or --config each get their own folder.
    Each holds events.mcap and manifest.json; an existing run directory (the same config and seed) is never
    overwritten without --force. An algorithm given twice runs once. Prints final errors per kind and
    strategy shares on stdout, progress on stderr. Ctrl-C or SIGTERM stops the run in progress: its
    events.mcap keeps every event so far and is flagged incomplete (exit 130 or 143).

    Examples:

      sgim-repro run --algorithm sgim-acts --seeds 0-9   # runs/sgim-acts-s0..s9

      sgim-repro run -a sagg-riac --env reach --movements 5000

      sgim-repro run -a sagg-riac --env toy_env:make --movements 300

      sgim-repro run --movements 2000 --viewer serve --port 0 --web-port 0
    """
    from sgim_repro.inputs import parse_seed_list
    from sgim_repro.run_dirs import RunInterrupted, run_dir_name

    try:
        seed_list = parse_seed_list(seeds, "the list")
    except ValueError as exc:
        raise typer.BadParameter(str(exc), param_hint="--seeds") from None
    cfgs = _distinct([build_config(a, config, set_, movements=movements, env=env) for a in (algorithm or [None])])
    refuse_overwrite([out / run_dir_name(cfg, s) for cfg in cfgs for s in seed_list], force)
    state: dict = {"done": [], "current": None}
    live = None
    if viewer != "none":  # its options checked and (serve) the server started before anything runs
        from sgim_repro.viewers.live import LiveView

        try:
            live = LiveView(viewer, port=port, web_port=web_port, bind=bind, animate=animate)
        except ValueError as exc:  # ServeError too: a busy port, equal ports, a server that does not start
            fail(str(exc))
    try:
        try:
            stages = Stages("run", quiet)
            worlds = _worlds(cfgs, stages)  # and every run refused that cannot run there, before anything is written
            writable_folder(out, "--out")
            _run_all(cfgs, seed_list, out, force, live, stages, state, worlds)
        except RunInterrupted as exc:
            fail(exc.message(), exc.exit_code)
        except Interrupted as exc:  # between runs, while building a world, or a third signal while finalising
            n, left = len(state["done"]), len(cfgs) * len(seed_list) - len(state["done"])
            now = state["current"]
            where = f"{now / 'events.mcap'} is an incomplete prefix" if now else "no run was in progress"
            fail(f"interrupted by {exc}: {n} run(s) complete, {left} not; {where}", 128 + exc.signum)
        if live is not None:
            live.finish(typer.echo)  # serve: until Ctrl-C or SIGTERM, then stops the server
    finally:
        if live is not None:
            live.stop()  # an error or a signal: no server left behind


def _distinct(cfgs: list) -> list:
    """The configs in order, each once: ``-a random -a random`` runs random once (said on stderr)."""
    from sgim_repro.config import config_hash

    seen: dict[str, object] = {}
    for cfg in cfgs:
        key = config_hash(cfg, 64)
        if key in seen:
            typer.echo(f"note: --algorithm {cfg.algorithm} is given more than once; running it once", err=True)
            continue
        seen[key] = cfg
    return list(seen.values())


def _worlds(cfgs, stages: Stages) -> dict:
    """The world of every config (by world id), each config checked to run in it (else a one-line error)."""
    from sgim_repro.config import ConfigError
    from sgim_repro.experiment import check_runnable, load_world, world_id

    worlds: dict = {}
    for cfg in cfgs:
        key = world_id(cfg)
        if key not in worlds:
            worlds[key] = load_world(cfg, progress=lambda m: stages.line(f"building the world: {m}"))
        try:
            check_runnable(cfg, worlds[key])
        except ConfigError as exc:
            fail(f"{cfg.algorithm} on {cfg.env}: {exc}")
    return worlds


def _run_all(
    cfgs, seed_list: list[int], out: Path, force: bool, live, stages: Stages, state: dict, worlds: dict
) -> None:
    """Every (config, seed) run in turn, each a stage of the progress (a bar on a terminal, else one line on
    stderr), its result printed on stdout once its bar is gone; signals are acted on between episodes.

    ``state``: ``done`` (the run directories completed) and ``current`` (the one in progress, or None).
    """
    from sgim_repro.experiment import WorldError, world_id
    from sgim_repro.run_dirs import RunExistsError, run_dir_name, run_to_dir

    n_runs, i = len(cfgs) * len(seed_list), 0
    for cfg in cfgs:
        key = world_id(cfg)
        for s in seed_list:
            i += 1
            extra = _viewer_sink(live, cfg, s, out, worlds[key])
            state["current"] = out / run_dir_name(cfg, s)
            text = f"{cfg.algorithm} seed {s} ({i} of {n_runs}): {cfg.movements:,} movements"
            try:
                with stages.stage(text, total=cfg.movements) as update, deferred_signals():
                    # a signal stops the run at the end of an episode, never mid-event
                    summary = run_to_dir(
                        cfg,
                        s,
                        out,
                        force=force,
                        world=worlds[key],
                        extra_sink=extra,
                        progress=lambda n, total, update=update: (update(n, total), check_signals()),
                    )
            except RunExistsError as exc:
                fail(str(exc))
            except WorldError as exc:  # the world broke mid-run: its record is a flagged prefix
                d = state["current"]
                fail(f"{exc}; {d / 'events.mcap'} keeps every event before it, flagged incomplete")
            state["done"].append(summary.path)
            state["current"] = None
            f = summary.final  # printed once the run's bar is gone
            errs = ", ".join(f"{k} {v:.4f}" for k, v in sorted(f.final_errors.items()))
            shares = ", ".join(f"{k} {v:.0%}" for k, v in summary.strategy_shares.items())
            kinds = ", ".join(f"{k} {v:.0%}" for k, v in summary.kind_shares.items())
            typer.echo(
                f"{summary.path}: {f.movements} movements in {summary.seconds:.1f} s; final error {f.final_mean_error:.4f} "
                f"({errs}); strategies: {shares}; chosen outcomes: {kinds}"
            )
            check_signals()  # a signal held since the run's last episode: stop before the next run


def _viewer_sink(live, cfg, seed: int, out: Path, world):
    """A Rerun sink for ``--viewer`` (``live``: a :class:`~sgim_repro.viewers.live.LiveView`), or None."""
    if live is None:
        return None
    from sgim_repro.config import config_hash
    from sgim_repro.run_dirs import run_dir_name
    from sgim_repro.viewers.replay import recording_id

    rid = recording_id(cfg.algorithm, seed, config_hash(cfg))
    name = run_dir_name(cfg, seed)
    path = out / f"{name}.rrd.tmp" if live.mode == "save" else None  # moved into the run directory when done
    return _SavedRecording(live.sink(rid, world, path), path, out / name)


class _SavedRecording:
    """Closes the Rerun sink, then moves a saved .rrd into the run directory."""

    def __init__(self, sink, tmp: Path | None, run_dir: Path) -> None:
        self.sink, self.tmp, self.run_dir = sink, tmp, run_dir

    def emit(self, event) -> None:
        self.sink.emit(event)

    def close(self) -> None:
        self.sink.close()
        if self.tmp is not None and self.tmp.exists():
            self.tmp.replace(self.run_dir / "recording.rrd")
