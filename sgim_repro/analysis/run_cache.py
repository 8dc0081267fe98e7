"""The runs a figure or a claim is computed from: stored run directories, or fresh seeded runs kept in
a content-addressed cache.

A cache entry is a folder named by the sha256 of (run config hash, seed, code hash, world data hash)
holding the run's ``events.mcap`` and its ``manifest.json``, which records those four inputs under
``"cache"``. It is written to a temporary folder and renamed into place, so an interrupted run leaves
nothing half-written. The code hash covers every source file that shapes a run (the world, the
learner, the loop, the events and their archive), so changed code never reuses stale runs, while a
change to a figure does not invalidate them.

Nothing in the cache is trusted: every hit is checked (the archive reads back complete with its CRCs,
its start event has the key's config hash, seed and world data hash, and the manifest records the
key's inputs); a bad entry is reported in one line, moved aside to ``.damaged/`` and recomputed. The
cache root holds a ``CACHEDIR.TAG`` naming it a sgim-repro run cache; ``cache clear`` deletes only
what it recognises as its own entries (docs/reliability.md).
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import sys
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from functools import cache
from pathlib import Path

from ..archive.reader import MAGIC, Archive, ArchiveError, read_archive
from ..archive.verify import config_of
from ..config import ConfigError, config_hash, get_value
from ..experiment import ALGORITHMS, RunConfig, load_world, world_id
from ..run_dirs import ARCHIVE, MANIFEST
from ..storage import staging_folder, user_cache_dir, write_bytes_atomic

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
    "run_dirs.py",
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


def key_inputs(cfg: RunConfig, seed: int, world_data_hash: str) -> dict:
    """What a run's cache key is computed from (recorded in its entry's manifest under ``"cache"``)."""
    return {
        "config_hash": config_hash(cfg, 64),
        "seed": seed,
        "code_hash": code_hash(),
        "world_data_hash": world_data_hash,
    }


def cache_key(cfg: RunConfig, seed: int, world_data_hash: str) -> str:
    """The content address of a run."""
    k = key_inputs(cfg, seed, world_data_hash)
    blob = json.dumps([k["config_hash"], seed, k["code_hash"], world_data_hash]).encode()
    return hashlib.sha256(blob).hexdigest()[:32]


def protocol_config(protocol: str, algorithm: str, base: RunConfig | None = None) -> RunConfig:
    """The run config of ``algorithm`` under a protocol."""
    if protocol not in PROTOCOLS:
        raise RunSelectionError(f"unknown protocol {protocol!r}; expected one of {', '.join(PROTOCOLS)}")
    import dataclasses

    return dataclasses.replace(base or RunConfig(), algorithm=algorithm, movements=PROTOCOLS[protocol]["movements"])


#: The file at a cache root that names it a sgim-repro run cache, in the Cache Directory Tagging format
#: (https://bford.info/cachedir/) so that backup tools skip the cache too; written with the first entry.
CACHE_TAG = "CACHEDIR.TAG"
_TAG_SIGNATURE = "Signature: 8a477f597d28d172789f06886806bc55"
_TAG_MARK = "sgim-repro run cache"
_TAG_TEXT = (
    f"{_TAG_SIGNATURE}\n"
    f"# This folder is a {_TAG_MARK}: one folder per run, named by its key (docs/reliability.md).\n"
    "# `sgim-repro cache clear` deletes those folders only.\n"
)
#: Where bad entries are moved aside, as ``<key>-<n>``.
DAMAGED = ".damaged"
_KEY = re.compile(r"[0-9a-f]{32}")
_DAMAGED_NAME = re.compile(r"[0-9a-f]{32}-[0-9]+")
_TEMP_NAME = re.compile(r"\.[0-9a-f]{32}\..+")  # store_run's mkdtemp(prefix=".<key>.")
_ENTRY_FILES = frozenset({ARCHIVE, MANIFEST, f".{MANIFEST}.tmp"})


class CacheError(ValueError):
    """A folder that is not a run cache was given to a command that would delete in it."""


class BadEntry(Exception):
    """A cache entry that is not the run of its key; the message says why, in words."""


def store_run(root: Path, key: str, cfg: RunConfig, seed: int, rb, world_data_hash: str) -> Path:
    """Verify a run's bytes (complete, CRC-clean, the config, seed and world asked for) and write them
    atomically to ``root / key``, the manifest recording the key's inputs; return that folder.

    Raises:
        RunSelectionError: the bytes are not the run that was asked for.
    """
    from ..archive.reader import read_archive_bytes

    final = root / key
    if (final / ARCHIVE).is_file():
        return final
    try:
        arc = read_archive_bytes(rb.archive, final / ARCHIVE)
        st = arc.started()
        manifest = json.loads(rb.manifest)
        if not isinstance(manifest, dict):
            raise ValueError("not a JSON object")
    except ArchiveError as exc:
        raise RunSelectionError(f"a worker returned a damaged run for {cfg.algorithm} seed {seed}: {exc}") from None
    except ValueError:
        raise RunSelectionError(
            f"a worker returned a manifest that is not a JSON object for {cfg.algorithm} seed {seed}"
        ) from None
    if (
        not arc.complete
        or st is None
        or st.seed != seed
        or st.config_hash != config_hash(cfg)
        or st.world_data_hash != world_data_hash
    ):
        raise RunSelectionError(f"a worker returned the wrong or an incomplete run for {cfg.algorithm} seed {seed}")
    manifest["cache"] = {"key": key, **key_inputs(cfg, seed, world_data_hash)}
    if not root.exists():  # a folder this tool makes is tagged as a cache; one the user had, never
        root.mkdir(parents=True, exist_ok=True)
        write_bytes_atomic(root / CACHE_TAG, _TAG_TEXT.encode())
    tmp = staging_folder(final)  # then renamed into place: the first writer wins, an entry is never replaced
    try:
        (tmp / ARCHIVE).write_bytes(rb.archive)
        (tmp / MANIFEST).write_text(json.dumps(manifest, indent=2, sort_keys=True) + "\n")
        try:
            os.rename(tmp, final)
        except OSError:
            if not (final / ARCHIVE).is_file():
                raise
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return final


def check_entry(folder: Path, cfg: RunConfig, seed: int, world_data_hash: str) -> Archive:
    """The archive of the cache entry ``folder``, checked to be the run of its key (the folder's name).

    Checked: the manifest records the key's inputs (config hash, seed, code hash, world data hash); the
    archive reads back complete with its CRCs; its start event has the config hash, seed and world data
    hash the key was computed from.

    Raises:
        BadEntry: why the entry is not that run, in words (one line).
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise BadEntry("it is not a folder")
    if not (folder / ARCHIVE).is_file():
        raise BadEntry(f"it has no {ARCHIVE}")
    want = {"key": folder.name, **key_inputs(cfg, seed, world_data_hash)}
    try:
        info = json.loads((folder / MANIFEST).read_bytes())
    except FileNotFoundError:
        raise BadEntry(f"it has no {MANIFEST}") from None
    except (OSError, ValueError) as exc:
        raise BadEntry(f"its {MANIFEST} is not JSON ({type(exc).__name__})") from None
    got = info.get("cache") if isinstance(info, dict) else None
    if not isinstance(got, dict):
        raise BadEntry(f"its {MANIFEST} does not record the key's inputs (not an entry of this sgim-repro)")
    wrong = [k for k in want if got.get(k) != want[k]]
    if wrong:
        raise BadEntry(
            f"its {MANIFEST} records another "
            + ", ".join(f"{k.replace('_', ' ')} ({got.get(k)!r}, the key's is {want[k]!r})" for k in wrong)
        )
    try:
        arc = read_archive(folder / ARCHIVE)
        st = arc.started()
    except ArchiveError as exc:
        raise BadEntry(_one_line(str(exc).replace(str(folder / ARCHIVE), f"its {ARCHIVE}"))) from None
    if not arc.complete:
        raise BadEntry(_one_line((arc.problem or "incomplete").replace(str(folder / ARCHIVE), f"its {ARCHIVE}")))
    if st is None:
        raise BadEntry(f"its {ARCHIVE} has no run_started event")
    if st.seed != seed or st.config_hash != config_hash(cfg) or st.world_data_hash != world_data_hash:
        raise BadEntry(
            f"its {ARCHIVE} is the run of {st.algorithm} seed {st.seed} (config {st.config_hash}, world data "
            f"{st.world_data_hash}), not the key's {cfg.algorithm} seed {seed} (config {config_hash(cfg)}, world data "
            f"{world_data_hash})"
        )
    return arc


def _one_line(text: str) -> str:
    return " ".join(text.split())


def set_aside(root: Path, key: str) -> Path | None:
    """Move the entry ``root / key`` to ``root / .damaged / <key>-<n>`` (never deleting it); return where it
    went, or None when it was already gone (another process moved it)."""
    dmg = root / DAMAGED
    dmg.mkdir(exist_ok=True)
    n = 1
    while True:
        dest = dmg / f"{key}-{n}"
        if not dest.exists():
            try:
                os.rename(root / key, dest)
                return dest
            except FileNotFoundError:
                return None
            except OSError:
                if not dest.exists():
                    raise
        n += 1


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
    warn: Callable[[str], None] | None = None,
) -> list[RunRecord]:
    """Every (config, seed) run, from the cache or made by ``executor`` (default: ``jobs`` local processes).

    The runs of every config with every seed: :func:`fresh_jobs` of their product.
    """
    configs, seeds = list(configs), list(seeds)
    return fresh_jobs(
        [(c, s) for c in configs for s in seeds],
        jobs=jobs,
        executor=executor,
        cache_dir=cache_dir,
        progress=progress,
        warn=warn,
    )


def fresh_jobs(
    pairs: Iterable[tuple[RunConfig, int]],
    *,
    jobs: int = 1,
    executor=None,
    cache_dir: Path | None = None,
    progress: Callable[[int, int], None] | None = None,
    warn: Callable[[str], None] | None = None,
) -> list[RunRecord]:
    """The run of each (config, seed) pair, in order: from the cache, or made by ``executor`` (default:
    ``jobs`` local processes).

    Every cache hit is checked (:func:`check_entry`); a bad entry is reported to ``warn`` (default: one
    line on stderr), moved aside to ``.damaged/`` and recomputed with the missing runs.

    Raises:
        RunSelectionError: a worker returned a run that is not the one asked for.
    """
    from .executors import LocalExecutor

    if warn is None:

        def warn(message: str) -> None:
            print(message, file=sys.stderr, flush=True)

    root = cache_root(cache_dir)
    todo = list(pairs)
    wh = world_hashes(dict.fromkeys(c for c, _ in todo))
    whs = [wh[world_id(c)] for c, _ in todo]
    keys = [cache_key(c, s, w) for (c, s), w in zip(todo, whs, strict=True)]
    archives: dict[int, Archive] = {}
    for i, ((c, s), k) in enumerate(zip(todo, keys, strict=True)):
        if not os.path.lexists(root / k):
            continue
        try:
            archives[i] = check_entry(root / k, c, s, whs[i])
        except BadEntry as why:
            dest = set_aside(root, k)
            where = f"moved to {dest}" if dest is not None else "already moved aside"
            warn(f"run cache: bad entry {root / k} ({c.algorithm} seed {s}): {why}; {where}, recomputing it")
    missing = [i for i in range(len(todo)) if i not in archives]
    done = len(todo) - len(missing)
    if progress:
        progress(done, len(todo))
    if missing:
        ex = executor or LocalExecutor(jobs)

        def on_done(j: int, rb) -> None:
            nonlocal done
            i = missing[j]
            store_run(root, keys[i], *todo[i], rb, whs[i])
            done += 1
            if progress:
                progress(done, len(todo))

        try:
            ex.map_runs([todo[i] for i in missing], on_done)
        finally:
            if executor is None:
                ex.close()
        for i in missing:
            c, s = todo[i]
            try:
                archives[i] = check_entry(root / keys[i], c, s, whs[i])
            except BadEntry as why:
                raise RunSelectionError(
                    f"the run of {c.algorithm} seed {s} just stored in {root / keys[i]} fails its check: {why}"
                ) from None
    return [RunRecord(c.algorithm, s, c, archives[i]) for i, (c, s) in enumerate(todo)]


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

    where = _settings(runs) + (f" --out {folder}" if folder else "")
    by_alg: dict[str, set[int]] = {}
    for r in runs:
        by_alg.setdefault(r.algorithm, set()).add(r.seed)
    if group_by is not None:  # every group must hold every algorithm and seed: check per group
        groups: dict[str, list[RunRecord]] = {}
        for r in runs:
            groups.setdefault(group_value(r.config, group_by), []).append(r)
        if len(groups) > 1:
            for members in groups.values():
                check_selection(members, algorithms, folder)
    missing = [a for a in algorithms if a not in by_alg]
    seeds = set().union(*by_alg.values()) if by_alg else set()
    if missing and any(r.config.person != "none" for r in runs):
        present = ",".join(sorted(by_alg))
        raise RunSelectionError(
            f"missing algorithm(s) {', '.join(missing)}: these are taught runs (a person answered them, sgim-repro "
            f"teach); teach the missing ones with `sgim-repro teach -a ALGORITHM --seed SEED{' --out ' + str(folder) if folder else ''}`"
            f", or draw the ones present with -a {present}"
        )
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
            own = _settings([r for r in runs if r.algorithm == a]) + (f" --out {folder}" if folder else "")
            raise RunSelectionError(
                f"{a} lacks seed(s) {seed_text(set(lack))}; make them with `sgim-repro run -a {a} --seeds {seed_text(set(lack))}{own}`"
            )

    def neutral(cfg: RunConfig) -> str:
        cfg = dataclasses.replace(cfg, algorithm="sgim-acts")
        if group_by is not None:
            from ..config import apply_values

            cfg = apply_values(cfg, {group_by: get_value(RunConfig(), group_by)})
        return config_hash(cfg)

    shared = {neutral(r.config) for r in runs if r.algorithm in set(algorithms)}
    if len(shared) > 1:
        raise RunSelectionError(
            f"the runs mix {len(shared)} different configs (beyond the algorithm"
            + (f" and {group_by}" if group_by else "")
            + "): use one protocol per folder, or --group-by the field that differs"
        )


def _settings(runs: list[RunRecord]) -> str:
    """The options that make a run like the first of ``runs`` (apart from its algorithm and seed), for a
    suggested command: ``--movements``, ``--env`` and ``--set`` for every field that differs from the default."""
    import dataclasses

    from ..config import differences, override_text

    if not runs:
        return ""
    cfg = runs[0].config
    diff = differences(cfg, dataclasses.replace(RunConfig(), algorithm=cfg.algorithm))
    parts = []
    if "movements" in diff:
        parts.append(f"--movements {diff.pop('movements')}")
    if "env" in diff:
        parts.append(f"--env {diff.pop('env')}")
    parts += [override_text(k, v) for k, v in diff.items()]
    return "".join(f" {p}" for p in parts)


def group_value(cfg: RunConfig, field: str) -> str:
    """The value of ``field`` (a dotted config path, e.g. ``learner.window``) in a run's config, as a label
    ``field=value``.

    Raises:
        RunSelectionError: ``field`` is not a config field.
    """
    try:
        return f"{field}={get_value(cfg, field)}"
    except ConfigError as exc:
        raise RunSelectionError(f"--group-by: {exc}") from None


def seed_text(seeds: set[int]) -> str:
    s = sorted(seeds)
    if s and s == list(range(s[0], s[-1] + 1)) and len(s) > 2:
        return f"{s[0]}-{s[-1]}"
    return ",".join(map(str, s))


def _our_files_only(d: Path) -> bool:
    """``d`` is a real folder holding nothing but files a cache entry holds."""
    if d.is_symlink() or not d.is_dir():
        return False
    return all(f.name in _ENTRY_FILES and f.is_file() and not f.is_symlink() for f in d.iterdir())


def _tagged(root: Path) -> bool:
    """``root`` holds our CACHEDIR.TAG."""
    tag = root / CACHE_TAG
    try:
        text = tag.read_text(errors="replace") if tag.is_file() and not tag.is_symlink() else ""
    except OSError:
        return False
    return text.startswith(_TAG_SIGNATURE) and _TAG_MARK in text


def _legacy_entry(d: Path) -> bool:
    """A complete-looking entry of a cache made before caches were tagged: a key-named folder holding only
    an MCAP archive and a JSON manifest of a run."""
    if not (_KEY.fullmatch(d.name) and _our_files_only(d) and (d / ARCHIVE).is_file()):
        return False
    try:
        with open(d / ARCHIVE, "rb") as f:
            magic = f.read(len(MAGIC))
        info = json.loads((d / MANIFEST).read_bytes())
    except (OSError, ValueError):
        return False
    return magic == MAGIC and isinstance(info, dict) and {"algorithm", "seed", "config_hash"} <= set(info)


def is_cache(root: Path) -> bool:
    """``root`` is a sgim-repro run cache: it holds our CACHEDIR.TAG, or (a cache made before the tag) at
    least one folder that is recognisably a run's entry."""
    root = Path(root)
    if not root.is_dir():
        return False
    return _tagged(root) or any(_legacy_entry(d) for d in root.iterdir())


def list_cache(cache_dir: Path | None = None) -> list[dict]:
    """One row per cache entry (a key-named folder): key, algorithm, seed, complete (as its manifest says),
    ``config_hash`` (16 hex digits), ``protocol`` (the protocol whose config the run has, else ``custom``: a
    sweep point, another world), bytes, and ``problem`` (None, or why the entry is broken, in words). Reads
    manifests, not archives."""
    root = cache_root(cache_dir)
    rows = []
    if not root.is_dir():
        return rows
    protocols: dict[str, dict[str, str]] = {}  # algorithm -> {config hash: protocol}, for the algorithms seen
    for d in sorted(root.iterdir()):
        if not _KEY.fullmatch(d.name) or d.is_symlink() or not d.is_dir():
            continue
        row = {"key": d.name, "algorithm": None, "seed": None, "complete": None, "problem": None}
        row |= {"config_hash": None, "protocol": None}
        row["bytes"] = sum(f.stat().st_size for f in d.iterdir() if f.is_file())
        info = None
        try:
            info = json.loads((d / MANIFEST).read_bytes())
        except FileNotFoundError:
            row["problem"] = f"no {MANIFEST}"
        except (OSError, ValueError):
            row["problem"] = f"{MANIFEST} is not JSON"
        if info is not None and not isinstance(info, dict):
            row["problem"] = f"{MANIFEST} is not a JSON object"
        elif info is not None:
            row.update(algorithm=info.get("algorithm"), seed=info.get("seed"), complete=info.get("complete"))
            row["config_hash"] = info.get("config_hash") if isinstance(info.get("config_hash"), str) else None
            row["protocol"] = _protocol_of(row["algorithm"], row["config_hash"], protocols)
        if row["problem"] is None and not (d / ARCHIVE).is_file():
            row["problem"] = f"no {ARCHIVE}"
        if row["problem"] is None and not _our_files_only(d):
            row["problem"] = "it holds files that are not a cache entry's (cache clear leaves it alone)"
        rows.append(row)
    return rows


def _protocol_of(algorithm, chash: str | None, hashes: dict[str, dict[str, str]]) -> str | None:
    """The protocol whose config of ``algorithm`` has config hash ``chash``, else ``custom``; None when the
    manifest does not say. ``hashes`` (algorithm -> {config hash: protocol}) is filled as algorithms are seen."""
    if not isinstance(algorithm, str) or chash is None:
        return None
    if algorithm not in hashes:
        try:
            hashes[algorithm] = {config_hash(protocol_config(p, algorithm)): p for p in PROTOCOLS}
        except ConfigError:  # not an algorithm of this sgim-repro
            hashes[algorithm] = {}
    return hashes[algorithm].get(chash, "custom")


def set_aside_entries(cache_dir: Path | None = None) -> list[Path]:
    """The bad entries moved aside to ``.damaged/``."""
    dmg = cache_root(cache_dir) / DAMAGED
    return sorted(d for d in dmg.iterdir() if _DAMAGED_NAME.fullmatch(d.name)) if dmg.is_dir() else []


@dataclass(frozen=True)
class Cleared:
    """What :func:`clear_cache` deleted, and what it left alone (names, relative to the cache root)."""

    entries: int
    set_aside: int
    temporaries: int
    kept: tuple[str, ...]


def clear_cache(cache_dir: Path | None = None) -> Cleared:
    """Delete the cache's entries, the bad entries set aside in ``.damaged/`` and our dot-named temporaries;
    nothing else (the CACHEDIR.TAG, and anything not recognisably ours, stay).

    Raises:
        CacheError: the folder is not a run cache (nothing is deleted).
    """
    root = cache_root(cache_dir)
    if not root.exists() and not root.is_symlink():
        return Cleared(0, 0, 0, ())
    if not is_cache(root):
        raise CacheError(
            f"{root} is not a sgim-repro run cache (no {CACHE_TAG} of ours, no run entries in it): nothing deleted"
        )
    entries = aside = temporaries = 0
    kept: list[str] = []
    for d in sorted(root.iterdir()):
        if d.name == CACHE_TAG and _tagged(root):
            continue
        if _KEY.fullmatch(d.name) and _our_files_only(d):
            shutil.rmtree(d)
            entries += 1
        elif _TEMP_NAME.fullmatch(d.name) and _our_files_only(d):
            shutil.rmtree(d)
            temporaries += 1
        elif d.name == DAMAGED and d.is_dir() and not d.is_symlink():
            for e in sorted(d.iterdir()):
                if _DAMAGED_NAME.fullmatch(e.name) and _our_files_only(e):
                    shutil.rmtree(e)
                    aside += 1
                else:
                    kept.append(f"{DAMAGED}/{e.name}")
            if not any(d.iterdir()):
                d.rmdir()
        else:
            kept.append(d.name)
    return Cleared(entries, aside, temporaries, tuple(kept))
