"""The runs a figure or a claim is computed from: stored run directories, or fresh seeded runs kept in
a content-addressed cache.

A cache entry is named by the sha256 of (run config hash, seed, code hash, world data hash), written
to a temporary folder and renamed into place, so an interrupted run leaves nothing half-written.
The code hash covers every source file that shapes a run (the world, the learner, the loop, the
events and their archive), so changed code never reuses stale runs, while a change to a figure does
not invalidate them.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import tempfile
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from functools import cache
from pathlib import Path

from ..archive.reader import Archive, ArchiveError, read_archive
from ..archive.verify import config_of
from ..config import config_hash
from ..env.world import user_cache_dir
from ..experiment import ALGORITHMS, RunConfig, load_world, world_id
from ..runner import ARCHIVE, MANIFEST

#: Protocols: seeds and movement budget. quick and tiny keep the paper's evaluation period.
PROTOCOLS: dict[str, dict] = {
    "paper": {"seeds": tuple(range(46)), "movements": 10_000},
    "quick": {"seeds": tuple(range(8)), "movements": 2_000},
    "tiny": {"seeds": (0, 1), "movements": 300},
}


class RunSelectionError(ValueError):
    """The runs asked for are missing, incomplete or inconsistent; the message says how to make them."""


@dataclass(frozen=True)
class RunRecord:
    """One run: its algorithm, seed, config and archive."""

    algorithm: str
    seed: int
    config: RunConfig
    archive: Archive

    @classmethod
    def of(cls, arc: Archive) -> RunRecord:
        """The record of an archive, its config and seed read from the archive itself."""
        cfg, seed = config_of(arc)
        return cls(cfg.algorithm, seed, cfg, arc)


#: The package files whose code shapes a run's record; figures, CLI, viewers and docs do not.
RUN_CODE = (
    "env",
    "learner",
    "data",
    "experiment.py",
    "events.py",
    "config.py",
    "seeding.py",
    "sinks.py",
    "runner.py",
    "archive/writer.py",
    "__init__.py",
)


@cache
def code_hash() -> str:
    """sha256 (16 hex) of the source and data files that shape a run (:data:`RUN_CODE`)."""
    import sgim_repro

    root = Path(sgim_repro.__file__).parent
    files: list[Path] = []
    for part in RUN_CODE:
        p = root / part
        files += sorted(f for f in p.rglob("*") if f.is_file()) if p.is_dir() else [p]
    h = hashlib.sha256()
    for f in files:
        if f.suffix in (".py", ".json") and "__pycache__" not in f.parts:
            h.update(f.relative_to(root).as_posix().encode())
            h.update(f.read_bytes())
    return h.hexdigest()[:16]


def cache_root(cache_dir: Path | None = None) -> Path:
    """The run cache folder (``$XDG_CACHE_HOME/sgim-repro/runs`` unless given)."""
    return Path(cache_dir) if cache_dir is not None else user_cache_dir() / "runs"


def cache_key(cfg: RunConfig, seed: int, world_data_hash: str) -> str:
    """The content address of a run."""
    blob = json.dumps([config_hash(cfg, 64), seed, code_hash(), world_data_hash]).encode()
    return hashlib.sha256(blob).hexdigest()[:32]


def protocol_config(protocol: str, algorithm: str, base: RunConfig | None = None) -> RunConfig:
    """The run config of ``algorithm`` under a protocol."""
    if protocol not in PROTOCOLS:
        raise RunSelectionError(f"unknown protocol {protocol!r}; expected one of {', '.join(PROTOCOLS)}")
    import dataclasses

    return dataclasses.replace(base or RunConfig(), algorithm=algorithm, movements=PROTOCOLS[protocol]["movements"])


def store_run(root: Path, key: str, cfg: RunConfig, seed: int, rb) -> Path:
    """Verify a run's bytes (complete, CRC-clean, the config and seed asked for) and write them
    atomically to ``root / key``; return that folder.

    Raises:
        RunSelectionError: the bytes are not the run that was asked for.
    """
    from ..archive.reader import read_archive_bytes

    final = root / key
    if (final / ARCHIVE).is_file():
        return final
    try:
        arc = read_archive_bytes(rb.archive, final / ARCHIVE)
    except ArchiveError as exc:
        raise RunSelectionError(f"a worker returned a damaged run for {cfg.algorithm} seed {seed}: {exc}") from None
    st = arc.started()
    if not arc.complete or st is None or st.seed != seed or st.config_hash != config_hash(cfg):
        raise RunSelectionError(f"a worker returned the wrong or an incomplete run for {cfg.algorithm} seed {seed}")
    root.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=root, prefix=f".{key}."))
    try:
        (tmp / ARCHIVE).write_bytes(rb.archive)
        (tmp / MANIFEST).write_bytes(rb.manifest)
        try:
            os.rename(tmp, final)
        except OSError:
            if not (final / ARCHIVE).is_file():
                raise
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return final


def world_hashes(configs: Iterable[RunConfig]) -> dict:
    """World data hash per distinct world (env, its config, the world config)."""
    out = {}
    for c in configs:
        k = world_id(c)
        if k not in out:
            out[k] = load_world(c).data_hash
    return out


def fresh_runs(
    configs: Iterable[RunConfig],
    seeds: Iterable[int],
    *,
    jobs: int = 1,
    executor=None,
    cache_dir: Path | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> list[RunRecord]:
    """Every (config, seed) run, from the cache or made by ``executor`` (default: ``jobs`` local processes)."""
    from .executors import LocalExecutor

    root = cache_root(cache_dir)
    configs = list(configs)
    todo = [(c, s) for c in configs for s in seeds]
    wh = world_hashes(configs)
    keys = [cache_key(c, s, wh[world_id(c)]) for c, s in todo]
    missing = [i for i, k in enumerate(keys) if not (root / k / ARCHIVE).is_file()]
    done = len(todo) - len(missing)
    if progress:
        progress(done, len(todo))
    if missing:
        ex = executor or LocalExecutor(jobs)

        def on_done(j: int, rb) -> None:
            nonlocal done
            i = missing[j]
            store_run(root, keys[i], *todo[i], rb)
            done += 1
            if progress:
                progress(done, len(todo))

        try:
            ex.map_runs([todo[i] for i in missing], on_done)
        finally:
            if executor is None:
                ex.close()
    return [
        RunRecord(c.algorithm, s, c, read_archive(root / k / ARCHIVE)) for (c, s), k in zip(todo, keys, strict=True)
    ]


def stored_runs(folder: Path) -> list[RunRecord]:
    """Every run directory under ``folder`` (``*/events.mcap``), sorted by algorithm then seed.

    Raises:
        RunSelectionError: no runs, or an incomplete or unreadable archive (named, with how to remake it).
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise RunSelectionError(f"{folder} is not a folder of runs (expected <algorithm>-s<seed>/{ARCHIVE} inside)")
    out = []
    for f in sorted(folder.glob(f"*/{ARCHIVE}")):
        try:
            arc = read_archive(f)
        except ArchiveError as exc:
            raise RunSelectionError(f"{exc}; remake it with `sgim-repro run ... --force`") from None
        if not arc.complete:
            raise RunSelectionError(
                f"{arc.problem}; remake it with `sgim-repro run --algorithm ... --seeds ... --out {folder} --force`"
            )
        out.append(RunRecord.of(arc))
    if not out:
        raise RunSelectionError(
            f"no runs in {folder}: make them with `sgim-repro run --algorithm sgim-acts --seeds 0-9 --out {folder}`"
        )
    order = {a: i for i, a in enumerate(ALGORITHMS)}
    return sorted(out, key=lambda r: (order.get(r.algorithm, 99), r.seed))


def check_selection(
    runs: list[RunRecord], algorithms: Iterable[str], folder: Path | None = None, group_by: str | None = None
) -> None:
    """Every needed algorithm present, each with the same seeds, and one config per algorithm apart from it.

    Raises:
        RunSelectionError: naming what is missing and the command that makes it.
    """
    import dataclasses

    where = f" --out {folder}" if folder else ""
    by_alg: dict[str, set[int]] = {}
    for r in runs:
        by_alg.setdefault(r.algorithm, set()).add(r.seed)
    if group_by is not None:  # every group must hold every algorithm and seed: check per group
        from .sweep import group_value

        groups: dict[str, list[RunRecord]] = {}
        for r in runs:
            groups.setdefault(group_value(r.config, group_by), []).append(r)
        if len(groups) > 1:
            for members in groups.values():
                check_selection(members, algorithms, folder)
    missing = [a for a in algorithms if a not in by_alg]
    seeds = set().union(*by_alg.values()) if by_alg else set()
    if missing:
        s = seed_text(seeds)
        raise RunSelectionError(
            f"missing algorithm(s) {', '.join(missing)}; make them with `sgim-repro run "
            + " ".join(f"-a {a}" for a in missing)
            + f" --seeds {s}{where}`"
        )
    for a in algorithms:
        lack = sorted(seeds - by_alg[a])
        if lack:
            raise RunSelectionError(
                f"{a} lacks seed(s) {seed_text(set(lack))}; make them with `sgim-repro run -a {a} --seeds {seed_text(set(lack))}{where}`"
            )

    def neutral(cfg: RunConfig) -> str:
        cfg = dataclasses.replace(cfg, algorithm="sgim-acts")
        if group_by is not None:
            from ..config import apply_values, get_value

            cfg = apply_values(cfg, {group_by: get_value(RunConfig(), group_by)})
        return config_hash(cfg)

    shared = {neutral(r.config) for r in runs if r.algorithm in set(algorithms)}
    if len(shared) > 1:
        raise RunSelectionError(
            f"the runs mix {len(shared)} different configs (beyond the algorithm"
            + (f" and {group_by}" if group_by else "")
            + "): use one protocol per folder, or --group-by the field that differs"
        )


def seed_text(seeds: set[int]) -> str:
    s = sorted(seeds)
    if s and s == list(range(s[0], s[-1] + 1)) and len(s) > 2:
        return f"{s[0]}-{s[-1]}"
    return ",".join(map(str, s))


def list_cache(cache_dir: Path | None = None) -> list[dict]:
    """One row per cached run: key, algorithm, seed, movements, bytes."""
    root = cache_root(cache_dir)
    rows = []
    for d in sorted(root.glob("*")):
        m = d / MANIFEST
        if d.name.startswith(".") or not m.is_file():
            continue
        info = json.loads(m.read_text())
        rows.append(
            {
                "key": d.name,
                "algorithm": info.get("algorithm"),
                "seed": info.get("seed"),
                "complete": info.get("complete"),
                "bytes": sum(f.stat().st_size for f in d.iterdir()),
            }
        )
    return rows


def clear_cache(cache_dir: Path | None = None) -> int:
    """Delete every cached run; return how many."""
    root = cache_root(cache_dir)
    n = 0
    for d in root.glob("*"):
        if d.is_dir():
            shutil.rmtree(d)
            n += not d.name.startswith(".")
    return n
