"""Turn archives into a Rerun recording: the ``.rrd`` is a regenerable view, never the record.

One archive gives a recording of that run (entity paths without a prefix); several give one recording
with each run under ``runs/<label>/`` and a blueprint that compares them (:func:`.blueprint.compare_layout`).
The same archives always give the same recording: ``rerun rrd compare`` finds two saves equal.
"""

from __future__ import annotations

import hashlib
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from sgim_repro.archive.reader import Archive, ArchiveError, read_archive
from sgim_repro.archive.verify import archive_path, config_of

from .animation import parse_episodes
from .blueprint import RunView
from .geometry import arm_bounds, table_bounds
from .rerun_sink import RerunSink, recording

if TYPE_CHECKING:
    from .serve import Server

#: movements between two sends when replaying: few, large chunks load faster in a viewer than many small ones
REPLAY_FLUSH = 20_000
#: seconds a viewer given by --connect has to take the recording
CONNECT_TIMEOUT = 30.0


def recording_id(algorithm: str, seed: int, config_hash: str) -> str:
    """``<algorithm>-s<seed>-<config hash>``: the same run always gets the same recording id."""
    return f"{algorithm}-s{seed}-{config_hash}"


def labels(names: Sequence[str]) -> list[str]:
    """Unique labels: a repeated name gets ``-2``, ``-3``, ... (entity paths must tell runs apart)."""
    seen: dict[str, int] = {}
    out = []
    for n in names:
        seen[n] = seen.get(n, 0) + 1
        out.append(n if seen[n] == 1 else f"{n}-{seen[n]}")
    return out


def replay(
    run: str | Path | Sequence[str | Path],
    mode: str,
    path: Path | None = None,
    *,
    trace: str = "sampled",
    animate: str = "auto",
    server=None,
    connect: str | None = None,
    timeline: str = "movement",
    env: str | None = None,
    trust_env: bool = False,
) -> int:
    """Feed the archive of each run to a :class:`RerunSink`; return the number of events replayed.

    Args:
        run: a run directory or archive, or several (one recording comparing them).
        mode: ``save``, ``spawn``, ``serve`` or ``connect`` (see :func:`~.rerun_sink.recording`).
        path: the .rrd file for ``save``.
        trace: movements drawn with arm and ball path: ``sampled`` (an episode's first, one every 50
            movements at most), ``first`` of each episode, ``all``, ``none``.
        animate: episodes animated on the ``animation`` timeline: ``auto``, ``none`` or ``3,40,...``.
        server: the :class:`~.serve.Server` for ``serve``; connect: the URL for ``connect``.
        timeline: the timeline the viewer starts on: ``movement`` or ``animation``.
        env, trust_env: an import-path world is rebuilt (its scene drawn) only when the user names it or trusts
            the archives (:func:`~sgim_repro.archive.trust.world_of_record`).

    Raises:
        ArchiveError: an archive is missing, damaged or not a run's, or names an import-path world the user
            did not name.
    """
    from sgim_repro.archive.trust import UntrustedWorldError, world_of_record

    runs = [run] if isinstance(run, (str, Path)) else list(run)
    archives = [read_archive(archive_path(r)) for r in runs]  # every archive is checked before any output
    starts = [a.started() for a in archives]
    seeds = [config_of(a)[1] for a in archives]
    ids = [recording_id(st.algorithm, seed, st.config_hash) for st, seed in zip(starts, seeds, strict=True)]
    worlds: dict[str, object] = {}
    for arc, st in zip(archives, starts, strict=True):
        if st.world_key not in worlds:
            try:
                worlds[st.world_key] = world_of_record(config_of(arc)[0], env=env, trust=trust_env, where=str(arc.path))
            except UntrustedWorldError as exc:
                raise ArchiveError(str(exc)) from None
    envs = [worlds[st.world_key].env for st in starts]
    bounds = [(table_bounds(e), arm_bounds(e), tuple(s.name for s in e.spaces)) for e in envs]
    if len(runs) == 1:
        views = [RunView(f"{starts[0].algorithm}-s{seeds[0]}", "", starts[0].algorithm, *bounds[0])]
        rid = ids[0]
    else:
        names = labels([f"{st.algorithm}-s{seed}" for st, seed in zip(starts, seeds, strict=True)])
        views = [RunView(n, f"runs/{n}/", st.algorithm, *b) for n, st, b in zip(names, starts, bounds, strict=True)]
        rid = "compare-" + hashlib.sha256("\n".join(ids).encode()).hexdigest()[:12]
    rec = recording(
        rid,
        mode,
        path,
        runs=views,
        server=server,
        connect=connect,
        timeline=timeline,
        animate=parse_episodes(animate) != "none",
    )
    total = 0
    try:
        for arc, view in zip(archives, views, strict=True):
            key = arc.started().world_key
            sink = RerunSink(
                rec,
                worlds[key],
                trace=trace,
                animate=animate,
                run=view,
                close_recording=False,
                flush_every=REPLAY_FLUSH,
                deterministic=True,
            )
            events = arc.events()
            try:
                for e in events:
                    sink.emit(e)
            finally:
                sink.close()
            total += len(events)
    finally:
        if mode == "connect":
            try:
                rec.flush(timeout_sec=CONNECT_TIMEOUT)
            except Exception as exc:  # noqa: BLE001 - rerun raises a bare RuntimeError on a timeout
                from .serve import ServeError

                rec.disconnect()
                raise ServeError(
                    f"--connect {connect}: the recording was not taken within {CONNECT_TIMEOUT:.0f} s ({exc}); "
                    "is a Rerun viewer or server listening there?"
                ) from None
        rec.disconnect()
    return total


@dataclass(frozen=True)
class Shown:
    """What :func:`show_runs` did.

    Attributes:
        events: the number of events replayed.
        url: where the recording was sent (``connect``).
        server: the server holding it (``serve``), left running: :func:`.serve.serve_until_interrupted`.
        incomplete: the archives drawn only up to their last good record (cut, or with bytes after the end).
    """

    events: int
    url: str | None
    server: Server | None
    incomplete: list[Archive]


def show_runs(
    runs: Sequence[str | Path],
    mode: str,
    save: Path | None = None,
    *,
    bind: str = "127.0.0.1",
    port: int = 9876,
    web_port: int = 9090,
    connect: str | None = None,
    **options,
) -> Shown:
    """Replay runs' archives into one recording (:func:`replay`, which ``options`` are passed to) and take it
    where ``mode`` says: ``save`` writes the .rrd ``save`` (replacing it), ``serve`` starts a server on
    ``bind:port`` with the web viewer on ``web_port``, ``connect`` sends it to the viewer or server at
    ``connect`` (``PORT``, ``HOST:PORT`` or a URL), ``spawn`` opens a native viewer.

    Raises:
        ArchiveError: as :func:`replay`.
        ServeError: the server does not start, or nothing answers at ``connect``. A server started is stopped
            on any error.
    """
    from .serve import check_reachable, connect_url, start_server

    server = url = None
    try:
        if mode == "serve":
            server = start_server(bind, port, web_port)
        elif mode == "connect":
            url = connect_url(connect)
            check_reachable(url)
        if save is not None and save.exists():
            save.unlink()
        n = replay(runs, mode, save, server=server, connect=url, **options)
    except BaseException:
        if server is not None:
            server.stop()
        raise
    archives = [read_archive(archive_path(r)) for r in runs]
    return Shown(n, url, server, [a for a in archives if not a.complete])
