"""What several benchmarks share (not a benchmark itself): a synthetic archive of random movements, an
archive re-written in another record schema, and the tabletop arm's source at a git revision.

Imported by the benchmark scripts from their own folder (``sys.path`` gets the folder first, so this works
under ``python -P`` too).
"""

from __future__ import annotations

import os
import subprocess
import tempfile
from pathlib import Path

import numpy as np


def synthetic_archive(path: Path, n: int) -> None:
    """Write ``n`` movement events (random policies and outcomes, seed 0) between a start and an end event to
    ``path`` (atomically), flushed every 10,000 movements as a long run would be."""
    from sgim_repro.archive.writer import McapSink
    from sgim_repro.events import Movement, RunFinished, RunStarted

    rng = np.random.default_rng(0)
    pol = rng.uniform(-1, 1, (n, 10)).round(15)
    val = np.c_[rng.uniform(-2.5, 2.5, n), rng.uniform(0, 8, n)]
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.unlink(missing_ok=True)
    sink = McapSink(tmp, flush_every=10_000)
    sink.emit(
        RunStarted(
            algorithm="sgim-acts",
            seed=0,
            strategies=("autonomous",),
            config={},
            config_hash="synthetic",
            world_key="-",
            world_data_hash="-",
            package_version="0",
        )
    )
    for i in range(n):
        sink.emit(
            Movement(
                index=i, episode=i // 10, policy=tuple(pol[i].tolist()), kind="throw", value=tuple(val[i].tolist())
            )
        )
    sink.emit(RunFinished(movements=n, episodes=n // 10, final_errors={"throw": 0.0}, final_mean_error=0.0))
    sink.close()
    os.replace(tmp, path)


def rewritten(src: Path, dst: Path, schema_version: int | None = None) -> Path:
    """The events of the archive ``src`` written again to ``dst`` by today's writer, in ``schema_version``
    (default: the current one)."""
    from sgim_repro.archive.reader import read_archive
    from sgim_repro.archive.writer import McapSink
    from sgim_repro.events import SCHEMA_VERSION

    sink = McapSink(dst, schema_version=schema_version or SCHEMA_VERSION)
    for e in read_archive(src).events():
        sink.emit(e)
    sink.close()
    return dst


ROOT = Path(__file__).resolve().parent.parent


def tabletop_source(rev: str, prefix: str) -> Path:
    """``sgim_repro/env/tabletop.py`` as it was at git revision ``rev``, written to a fresh temporary folder
    (named with ``prefix``) as ``tabletop.py``."""
    src = subprocess.run(
        ["git", "show", f"{rev}:sgim_repro/env/tabletop.py"], cwd=ROOT, capture_output=True, check=True
    ).stdout
    path = Path(tempfile.mkdtemp(prefix=prefix)) / "tabletop.py"
    path.write_bytes(src)
    return path
