"""``sgim-repro teach``: a person answers the learner's requests in the browser; the run is recorded like any other."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Literal

import typer

from sgim_repro.config import MAX_MOVEMENTS

from .common import (
    ConfigOpt,
    SetOpt,
    build_config,
    check_signals,
    complete_algorithm,
    deferred_signals,
    fail,
    refuse_overwrite,
    writable_folder,
)
from .progress import Stages


def teach_command(
    algorithm: Annotated[
        str,
        typer.Option(
            "--algorithm",
            "-a",
            help="The learner: sgim-acts (asks the person among its strategies), mimicry-N or emulation-N (N the "
            "person's teacher number: 4 beside the tabletop's three, 1 alone), sgim-d, or any algorithm of the "
            "registry.",
            autocompletion=complete_algorithm,
        ),
    ] = "sgim-acts",
    person: Annotated[
        Literal["beside", "only"],
        typer.Option(help="beside: the person is one more teacher after the world's three; only: the sole teacher."),
    ] = "beside",
    seed: Annotated[int, typer.Option(min=0, help="The run seed.")] = 0,
    movements: Annotated[
        int, typer.Option(min=1, max=MAX_MOVEMENTS, help="Movement budget (a person answers a few requests a minute).")
    ] = 500,
    config: ConfigOpt = None,
    set_: SetOpt = [],  # noqa: B006
    out: Annotated[Path, typer.Option(help="The folder to write the run directory into.")] = Path("runs"),
    force: Annotated[bool, typer.Option("--force", help="Overwrite an existing run directory.")] = False,
    port: Annotated[int, typer.Option(min=0, max=65535, help="The page's port (0: a free one).")] = 8765,
    bind: Annotated[
        str, typer.Option(help="The address to serve on: loopback unless you mean to let others teach.")
    ] = "127.0.0.1",
    answer_timeout: Annotated[
        float, typer.Option(min=1.0, help="Seconds a request waits for an answer before it ends as 'no answer'.")
    ] = 300.0,
    page_timeout: Annotated[
        float,
        typer.Option(
            min=1.0, help="Seconds without the page (closed) while a request is pending before the run stops."
        ),
    ] = 15.0,
    open_browser: Annotated[bool, typer.Option("--open/--no-open", help="Open the page in a web browser.")] = True,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress on stderr.")] = False,
) -> None:
    """Teach the learner yourself: it asks you for demonstrations in a web page while it runs.

    The learner runs on the tabletop world with you as a teacher (--person beside: teacher 4, beside the three
    built-in teachers; --person only: teacher 1, alone). When it asks you, the page shows the request in words
    and its goal on the table; you compose a movement with the sliders, preview it (executed in the learner's
    physics, animated), and submit it or skip. While a request is pending the learner waits; after
    --answer-timeout seconds the request ends as 'no answer' and the episode goes on without a demonstration.
    Every request, preview and answer (with your response time) is an event of the run's events.mcap:
    `sgim-repro verify` replays the run from them, with no person, to the same bytes (docs/teach.md).

    Closing the page with a request pending (no poll for --page-timeout seconds), Ctrl-C or SIGTERM stops the
    run: its events.mcap keeps every event so far, flagged incomplete.

    Examples:

      sgim-repro teach                 # SGIM-ACTS, you beside three teachers

      sgim-repro teach -a mimicry-1 --person only --movements 200 --port 0
    """
    from sgim_repro.config import ConfigError
    from sgim_repro.experiment import check_runnable, load_world, with_person
    from sgim_repro.run_dirs import RunInterrupted, run_dir_name, run_to_dir
    from sgim_repro.teach.person import Bridge, PersonTeacher, TeachingStopped
    from sgim_repro.teach.server import TeachServer, world_view

    cfg = build_config(algorithm, config, set_, movements=movements, person=person)
    if cfg.env != "tabletop":
        fail(f"teach runs on the tabletop world (the page draws its arm), not {cfg.env!r}")
    target = out / run_dir_name(cfg, seed)
    refuse_overwrite([target], force)
    stages = Stages("teach", quiet)
    world = load_world(cfg, progress=lambda m: stages.line(f"building the world: {m}"))
    bridge = Bridge(world.env, answer_timeout=answer_timeout, page_timeout=page_timeout, interrupt=check_signals)
    world = with_person(world, cfg, PersonTeacher(bridge))
    try:
        check_runnable(cfg, world)
    except ConfigError as exc:
        fail(f"{cfg.algorithm}: {exc}")
    writable_folder(out, "--out")
    try:
        server = TeachServer(bridge, world_view(world.env), host=bind, port=port)
        server.start()
    except (OSError, ValueError) as exc:
        fail(f"cannot serve the teaching page on {bind}:{port}: {exc}")
    try:
        typer.echo(f"teach: the page is at {server.url} (Ctrl-C stops the run)", err=True)
        if open_browser:
            import webbrowser

            webbrowser.open(server.url)
        text = f"{cfg.algorithm} seed {seed}, taught: {cfg.movements:,} movements"
        try:
            with stages.stage(text, total=cfg.movements) as update, deferred_signals():
                summary = run_to_dir(
                    cfg,
                    seed,
                    out,
                    force=force,
                    world=world,
                    extra_sink=bridge,
                    progress=lambda n, total: (update(n, total), check_signals()),
                )
        except RunInterrupted as exc:
            bridge.finish("stopped")
            fail(exc.message(), exc.exit_code)
        except TeachingStopped as exc:
            bridge.finish("stopped")
            fail(f"{exc}; {target / 'events.mcap'} keeps every event before it, flagged incomplete")
        bridge.told_page()  # the page says the run is over before the server goes
    finally:
        server.stop()
    asked = bridge.state()["requests"]
    counts = {a: sum(r["answer"] == a for r in asked) for a in ("demonstration", "skip", "no answer")}
    f = summary.final
    typer.echo(
        f"{summary.path}: {f.movements} movements in {summary.seconds:.1f} s; final error {f.final_mean_error:.4f}; "
        f"{len(asked)} request(s) to the person: {counts['demonstration']} answered, {counts['skip']} skipped, "
        f"{counts['no answer']} unanswered"
    )
