"""Where runs execute: local worker processes (default) or a Dask cluster, behind one interface.

A job runs one (config, seed) in a scratch folder on the worker and returns the run's bytes (archive
and manifest); the client verifies them (CRCs, completeness, the seed and config asked for) and writes
them atomically. A worker that dies mid-run has its job retried elsewhere (Dask reschedules tasks of
lost workers); since a run is deterministic, the retried run gives the same bytes.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from multiprocessing import get_context
from pathlib import Path

from ..config import from_dict, to_dict


@dataclass(frozen=True)
class RunBytes:
    """A finished run as it travels from a worker: the archive and manifest bytes."""

    algorithm: str
    seed: int
    archive: bytes
    manifest: bytes


def run_job(config: dict, seed: int) -> RunBytes:
    """Execute one run on this worker; return its bytes (nothing is left on the worker)."""
    from ..experiment import RunConfig, load_world
    from ..run_dirs import ARCHIVE, MANIFEST, run_to_dir

    cfg = from_dict(RunConfig, config, "a job")
    with tempfile.TemporaryDirectory(prefix="sgim-repro-job-") as tmp:
        d = run_to_dir(cfg, seed, Path(tmp), world=load_world(cfg)).path
        return RunBytes(cfg.algorithm, seed, (d / ARCHIVE).read_bytes(), (d / MANIFEST).read_bytes())


class LocalExecutor:
    """``jobs`` local worker processes, one run each, started by a fork server where there is one (else
    spawned): never forked from this process, whose polars (used by the archive writer's columnar copy) may
    have started threads, which a forked child would inherit locked."""

    def __init__(self, jobs: int = 1) -> None:
        self.jobs = max(1, jobs)

    def map_runs(self, jobs: list[tuple], on_done: Callable[[int, RunBytes], None]) -> None:
        """Run every ``(RunConfig, seed)``; call ``on_done(i, bytes)`` as each finishes (any order)."""
        args = [(to_dict(c), s) for c, s in jobs]
        if self.jobs == 1 or len(args) == 1:
            for i, (c, s) in enumerate(args):
                on_done(i, run_job(c, s))
            return
        ctx = get_context("forkserver") if hasattr(os, "fork") else get_context("spawn")
        with ProcessPoolExecutor(self.jobs, mp_context=ctx) as pool:
            futs = {pool.submit(run_job, c, s): i for i, (c, s) in enumerate(args)}
            for f in as_completed(futs):
                on_done(futs[f], f.result())

    def close(self) -> None:
        """Nothing to release."""


class DaskExecutor:
    """Runs on a Dask distributed cluster: ``scheduler`` address, or a local cluster on loopback.

    Args:
        scheduler: e.g. ``tcp://10.0.0.5:8786``; None starts a ``LocalCluster`` of ``workers``
            processes bound to 127.0.0.1 (no dashboard).
        workers: local cluster size.
        retries: extra attempts of a run whose task raised (worker deaths are rescheduled by Dask).
    """

    def __init__(self, scheduler: str | None = None, workers: int = 2, retries: int = 2, timeout: float = 10.0) -> None:
        try:
            from dask.distributed import Client, LocalCluster
        except ImportError:
            raise RuntimeError("the Dask executor needs Dask distributed: pip install 'sgim-repro[dask]'") from None
        self._cluster = None
        try:
            if scheduler is None:
                self._cluster = LocalCluster(
                    n_workers=workers,
                    threads_per_worker=1,
                    processes=True,
                    host="127.0.0.1",
                    dashboard_address="127.0.0.1:0",
                )
                self.client = Client(self._cluster, timeout=timeout)
            else:
                self.client = Client(scheduler, timeout=timeout)
        except (OSError, TimeoutError) as exc:
            if self._cluster is not None:
                self._cluster.close()
            raise RuntimeError(f"cannot reach the Dask scheduler {scheduler or '(local cluster)'}: {exc}") from None
        self.retries = retries

    def map_runs(self, jobs: list[tuple], on_done: Callable[[int, RunBytes], None]) -> None:
        """Submit every run; call ``on_done`` as each finishes (any order)."""
        from dask.distributed import as_completed as dask_completed

        futs = {}
        for i, (c, s) in enumerate(jobs):
            f = self.client.submit(
                run_job,
                to_dict(c),
                s,
                pure=False,
                retries=self.retries,
                key=f"sgim-run-{c.algorithm}-s{s}-{i}-{os.getpid()}",
            )
            futs[f.key] = (i, f)
        for f in dask_completed([f for _, f in futs.values()]):
            i, _ = futs[f.key]
            on_done(i, f.result())

    def close(self) -> None:
        """Close the client (and the local cluster, if we started it)."""
        self.client.close()
        if self._cluster is not None:
            self._cluster.close()


def make_executor(kind: str, *, jobs: int | None = None, scheduler: str | None = None):
    """``local`` (``jobs`` processes, default the number of cores) or ``dask`` (``scheduler`` or a local cluster)."""
    if kind == "local":
        if scheduler is not None:
            raise ValueError("--scheduler goes with --executor dask")
        return LocalExecutor(jobs or os.cpu_count() or 1)
    if kind == "dask":
        return DaskExecutor(scheduler, workers=jobs or 2)
    raise ValueError(f"unknown executor {kind!r}; expected local or dask")
