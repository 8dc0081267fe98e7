"""Turn archives into a Rerun recording: the ``.rrd`` is a regenerable view, never the record.

One archive gives a recording of that run (entity paths without a prefix); several give one recording
with each run under ``runs/<label>/`` and a blueprint that compares them (:func:`.blueprint.compare_layout`).
The same archives always give the same recording: ``rerun rrd compare`` finds two saves equal.
"""

from __future__ import annotations

import hashlib
from collections.abc import Sequence
from pathlib import Path

from sgim_repro.archive.reader import ArchiveError, read_archive
from sgim_repro.archive.verify import archive_path, config_of

from .blueprint import RunView
from .geometry import arm_bounds, table_bounds
from .rerun_sink import RerunSink, recording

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
    rec = recording(rid, mode, path, runs=views, server=server, connect=connect, timeline=timeline)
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
