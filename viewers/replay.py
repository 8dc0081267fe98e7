"""Turn any archive into a Rerun recording: the ``.rrd`` is a regenerable view, never the record."""

from __future__ import annotations

from pathlib import Path

from sgim_repro.archive.reader import read_archive
from sgim_repro.archive.verify import archive_path, config_of

from .rerun_sink import RerunSink, recording


def recording_id(algorithm: str, seed: int, config_hash: str) -> str:
    """``<algorithm>-s<seed>-<config hash>``: the same run always gets the same recording id."""
    return f"{algorithm}-s{seed}-{config_hash}"


def replay(run: str | Path, mode: str, path: Path | None = None, *, trace: str = "first") -> int:
    """Feed the archive of ``run`` to a :class:`RerunSink`; return the number of events replayed.

    Args:
        run: run directory or archive.
        mode: ``save``, ``spawn`` or ``serve`` (see :func:`recording`).
        path: the .rrd file for ``save``.
        trace: movements drawn with arm and ball path: ``first`` of each episode, ``all``, ``none``.
    """
    from sgim_repro.experiment import load_world

    arc = read_archive(archive_path(run))
    cfg, seed = config_of(arc)
    world = load_world(cfg)
    st = arc.started()
    sink = RerunSink(recording(recording_id(st.algorithm, seed, st.config_hash), mode, path), world, trace=trace)
    events = arc.events()
    for e in events:
        sink.emit(e)
    sink.close()
    return len(events)
