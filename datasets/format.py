"""The dataset format: build (deterministic) and open (:func:`load`), and its tables.

Verifying and unpacking a dataset on disk is :mod:`~sgim_repro.datasets.folder`'s; fetching one by name,
:mod:`~sgim_repro.datasets.registry`'s.

**Cached tables.** The MCAP archives are the record; the eight tables are derived from them, and kept as
Parquet files in the user cache folder (``tables/<key>/``, see :func:`sgim_repro.storage.user_cache_dir`) once
built, so that a second load reads them instead of decoding the archives again (and :meth:`Dataset.table`
with ``lazy=True`` is a scan). The key is the sha256 of the runs' names and their archives' sha256 (from the
verified index) and :data:`~sgim_repro.archive.tables.TABLE_VERSION` (the tables' code): another dataset, a
changed archive or new table code has another key and never sees the old files. A cache folder holds a
``manifest.json`` with the size and sha256 of each Parquet file; the files are checked against it (and their
schemas against the tables') before use, and anything that does not check out (a truncated or altered file,
a missing manifest) is rebuilt from the archives with a :class:`TableCacheWarning`, never an error. A cache
that cannot be written (a read-only or full disk) warns the same way and the tables are used from memory.
Nothing in the dataset's own folder is written.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import tarfile
import warnings
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import polars as pl

from sgim_repro.archive import tables as archive_tables
from sgim_repro.archive.columnar import ATTACHMENT, COPY_TABLES
from sgim_repro.archive.reader import Archive, ArchiveError, read_archive, read_archive_bytes, read_archive_summary
from sgim_repro.archive.tables import TABLE_NAMES, schemas, tables
from sgim_repro.config import canonical_json
from sgim_repro.inputs import read_input
from sgim_repro.run_dirs import ARCHIVE, MANIFEST
from sgim_repro.storage import atomic_folder, atomic_open, user_cache_dir

from .folder import read_index, read_verified, sha256_bytes, sha256_file, unpack, verify_folder
from .registry import datasets_dir, ensure_dir, fetch
from .schema import FORMAT, INDEX, DatasetError, check_index, check_name, check_version, show

__all__ = [
    "FORMAT",
    "INDEX",
    "Dataset",
    "DatasetError",
    "TableCacheWarning",
    "build",
    "load",
    "unpack",
    "verify_folder",
]

CACHE_MANIFEST = "manifest.json"


class TableCacheWarning(UserWarning):
    """Cached tables that did not check out (rebuilt from the archives), or a cache that could not be written."""


def _run_dirs(paths: list[Path]) -> list[Path]:
    """Run directories given directly or found one level below the given folders."""
    out = []
    for p in paths:
        p = Path(p)
        if (p / ARCHIVE).is_file():
            out.append(p)
        elif p.is_dir() and any(p.glob(f"*/{ARCHIVE}")):
            out += sorted(d.parent for d in p.glob(f"*/{ARCHIVE}"))
        else:
            raise DatasetError(f"{p} is neither a run directory (holding {ARCHIVE}) nor a folder of them")
    return out


def _write_tar(files: dict[str, bytes], out: Path) -> None:
    with atomic_open(out) as f, tarfile.open(fileobj=f, mode="w", format=tarfile.GNU_FORMAT) as tar:
        for p in [INDEX, *sorted(k for k in files if k != INDEX)]:
            info = tarfile.TarInfo(p)
            info.size, info.mtime, info.mode, info.uid, info.gid, info.uname, info.gname = (
                len(files[p]),
                0,
                0o644,
                0,
                0,
                "",
                "",
            )
            tar.addfile(info, io.BytesIO(files[p]))


def _write_folder(files: dict[str, bytes], out: Path) -> None:
    with atomic_folder(out) as tmpd:
        for p, b in files.items():
            (tmpd / p).parent.mkdir(parents=True, exist_ok=True)
            (tmpd / p).write_bytes(b)


def build(
    runs: list[Path],
    *,
    name: str,
    version: str,
    out: Path,
    description: str = "",
    licence: str | None = None,
    force: bool = False,
) -> Path:
    """Build a dataset from run directories; ``out`` ending in ``.tar`` makes one file, else a folder.

    ``licence`` (an SPDX id such as ``CC-BY-4.0``) is written into the index only when given: the data are the
    user's, and no licence is chosen for them.

    Deterministic: the same runs give the same bytes (sorted members, fixed tar headers, canonical JSON).

    Raises:
        DatasetError: a bad name or version, a run that is incomplete or unreadable, two runs with the same
            name, ``out`` exists without ``force`` (or, with it, is not a file for a ``.tar`` / not a dataset
            folder: nothing else is ever replaced), or ``out`` cannot be written (no temporary is left).
    """
    name = check_name(name, "dataset name")
    version = check_version(version, "dataset version")
    out = Path(out)
    if out.exists() or out.is_symlink():
        if not force:
            raise DatasetError(f"{out} exists; pass --force to overwrite it")
        if out.suffix == ".tar" and not out.is_file():
            raise DatasetError(f"{out} exists and is not a file: refusing to replace it")
        if out.suffix != ".tar" and not (out.is_dir() and (out / INDEX).is_file()):
            raise DatasetError(f"{out} exists and is not a dataset folder (no {INDEX}): refusing to replace it")
    files: dict[str, bytes] = {}
    entries = []
    configs: dict[str, dict] = {}
    for d in _run_dirs(runs):
        try:
            arc = read_archive(d / ARCHIVE)
        except ArchiveError as exc:
            raise DatasetError(str(exc)) from None
        if not arc.complete:
            raise DatasetError(f"{arc.problem}: a dataset holds complete runs only")
        st = arc.started()
        rid = check_name(f"{st.algorithm}-s{st.seed}", f"{d / ARCHIVE}: the run name")
        if f"{rid}/{ARCHIVE}" in files:
            raise DatasetError(f"two runs named {rid} (from {d}): a dataset holds one run per algorithm and seed")
        for fname in (ARCHIVE, MANIFEST):
            if (d / fname).is_file():
                try:
                    files[f"{rid}/{fname}"] = (d / fname).read_bytes()
                except OSError as exc:
                    raise DatasetError(f"{d / fname} is unreadable: {exc}") from None
        configs.setdefault(st.algorithm, st.config)
        entries.append({"run": rid, "algorithm": st.algorithm, "seed": st.seed, "config_hash": st.config_hash})
    if not entries:
        raise DatasetError("no runs given")
    entries.sort(key=lambda e: e["run"])
    index = {
        "format": FORMAT,
        "name": name,
        "version": version,
        "description": description,
        **({"licence": licence} if licence else {}),
        "protocol": {
            "algorithms": sorted(configs),
            "seeds": sorted({e["seed"] for e in entries}),
            "movements": sorted({c["movements"] for c in configs.values()}),
        },
        "configs": configs,
        "runs": entries,
        "files": [{"path": p, "sha256": sha256_bytes(b), "bytes": len(b)} for p, b in sorted(files.items())],
    }
    check_index(index, f"the index built for {out}")  # what this writes, load reads back
    files[INDEX] = (canonical_json(index) + "\n").encode()
    try:
        # temporaries beside the target: the final rename stays on one filesystem
        out.parent.mkdir(parents=True, exist_ok=True)
        (_write_tar if out.suffix == ".tar" else _write_folder)(files, out)
    except OSError as exc:
        raise DatasetError(f"{out} could not be written: {exc}") from None
    return out


@dataclass
class Dataset:
    """An opened, verified dataset: its index and, on first use, its runs' archives and tables.

    ``cache``: keep the tables as Parquet in the user cache folder and read them from there when they are
    (see the module docstring); False builds them from the archives every time and writes nothing.
    """

    path: Path
    index: dict
    cache: bool = True
    _archives: list[Archive] | None = field(default=None, repr=False)
    _tables: dict[str, pl.DataFrame] = field(default_factory=dict, repr=False)
    _files: dict[str, Path] | None = field(default=None, repr=False)  # the cached tables, once checked

    @property
    def name(self) -> str:
        """``name@version``."""
        return f"{self.index['name']}@{self.index['version']}"

    def __repr__(self) -> str:
        """One line: name, runs, algorithms, seeds, movements and folder (not the nine configs of the index)."""
        runs = self.index.get("runs", [])
        proto = self.index.get("protocol", {})
        algs = sorted(proto.get("algorithms") or {r.get("algorithm") for r in runs} - {None})
        seeds = sorted(proto.get("seeds") or {r.get("seed") for r in runs} - {None})
        moves = proto.get("movements") or []
        span = f"{seeds[0]}-{seeds[-1]}" if seeds and seeds == list(range(seeds[0], seeds[-1] + 1)) else seeds
        shown = ", ".join(algs) if len(algs) <= 3 else f"{len(algs)} ({algs[0]} ... {algs[-1]})"
        return (
            f"<Dataset {self.name}: {len(runs)} runs, algorithms {shown}, seeds {span}, "
            f"movements {', '.join(f'{m:,}' for m in moves) or '?'}; {self.path}>"
        )

    def _read(self, r: dict, listed: dict, for_tables: bool = False) -> Archive:
        rel = f"{r['run']}/{ARCHIVE}"
        if rel not in listed:
            raise DatasetError(f"{self.path}/{INDEX}: run {show(r['run'])} has no hashed {ARCHIVE}")
        blob = read_verified(self.path, listed[rel], str(self.path))  # hashed as read: no window
        if for_tables:  # a whole archive with its columnar copy: its summary and copy suffice
            arc = read_archive_summary(self.path / rel, blob)
            if arc is not None and all(ATTACHMENT.format(name=n) in arc.attachments for n in COPY_TABLES):
                return arc
        try:
            return read_archive_bytes(blob, self.path / rel)
        except ArchiveError as exc:
            raise DatasetError(str(exc)) from None

    def _each_archive(self, for_tables: bool = False) -> Iterator[Archive]:
        """The runs' archives in the index's order, none kept: each is read (and hashed) in a worker thread
        while the one before is decoded (the hash, zstd and polars release the GIL); errors come in order.
        ``for_tables``: an archive with a whole columnar copy is read from its summary alone."""
        if self._archives is not None:
            yield from self._archives
            return
        listed = {e["path"]: e for e in self.index["files"]}
        runs = self.index["runs"]
        with ThreadPoolExecutor(1, thread_name_prefix="sgim-read") as pool:
            ahead = pool.submit(self._read, runs[0], listed, for_tables) if runs else None
            for r in runs[1:]:
                arc = ahead.result()
                ahead = pool.submit(self._read, r, listed, for_tables)
                yield arc
            if ahead is not None:
                yield ahead.result()

    def archives(self) -> list[Archive]:
        """The runs' archives, read (with CRCs) on first use, in the index's order; each file's sha256 is
        checked on the very bytes parsed."""
        if self._archives is None:
            self._archives = list(self._each_archive())
        return self._archives

    def table(self, name: str, *, lazy: bool = False) -> pl.DataFrame | pl.LazyFrame:
        """One of the eight tables (see docs/record.md), built on first access (or read from the cache).

        ``lazy``: a :class:`polars.LazyFrame` instead, a scan of the cached Parquet file when the cache is on
        (nothing is read until it is collected), else of the table in memory.

        Raises:
            KeyError: an unknown table name.
            DatasetError: an archive that is missing, altered or unreadable (when the tables are built).
        """
        if name not in TABLE_NAMES:
            raise KeyError(f"unknown table {name!r}; tables: {', '.join(TABLE_NAMES)}")
        if self._tables:
            return self._tables[name].lazy() if lazy else self._tables[name]
        if self.cache and self._files is None:
            self._files = self._cached()
        if self._files is not None:
            if lazy:
                return pl.scan_parquet(self._files[name])
            kept = self._keep(self._files)
            if kept is not None:
                return kept[name]
        built = self._build()
        self._files = self._store(built) if self.cache else None
        if lazy and self._files is not None:
            return pl.scan_parquet(self._files[name])  # the built tables are not kept: the scan reads the cache
        self._tables = built
        return built[name].lazy() if lazy else built[name]

    def tables(self, *, lazy: bool = False) -> dict[str, pl.DataFrame] | dict[str, pl.LazyFrame]:
        """All eight tables (``lazy``: as LazyFrames, see :meth:`table`)."""
        if lazy:
            return {n: self.table(n, lazy=True) for n in TABLE_NAMES}
        self.table("runs")
        return dict(self._tables)

    @staticmethod
    def schemas() -> dict[str, dict]:
        """The tables' polars schemas."""
        return schemas()

    # ----- the cache of tables ---------------------------------------------------------------------------------
    def cache_key(self) -> str:
        """The sha256 naming this dataset's cached tables: its runs and their archives' sha256 (as the verified
        index lists them) and the tables' code version."""
        listed = {e["path"]: e["sha256"] for e in self.index["files"]}
        runs = [[r["run"], listed.get(f"{r['run']}/{ARCHIVE}")] for r in self.index["runs"]]
        key = {"archives": runs, "table_version": archive_tables.TABLE_VERSION}
        return hashlib.sha256(canonical_json(key).encode()).hexdigest()

    def cache_dir(self) -> Path:
        """Where this dataset's tables are cached (``<user cache>/tables/<key>``; it may not exist)."""
        return user_cache_dir() / "tables" / self.cache_key()[:32]

    def _build(self) -> dict[str, pl.DataFrame]:
        return tables(self._each_archive(for_tables=True))

    def _keep(self, files: dict[str, Path]) -> dict[str, pl.DataFrame] | None:
        """The cached tables read into memory (None, with a warning, if one cannot be read after all)."""
        try:
            self._tables = {n: pl.read_parquet(f) for n, f in files.items()}
        except (OSError, pl.exceptions.PolarsError) as exc:
            warnings.warn(
                f"{self.cache_dir()}: the cached tables of {self.name} cannot be read ({exc}); rebuilding them",
                TableCacheWarning,
                stacklevel=4,
            )
            self._files = None
            return None
        return self._tables

    def _cached(self) -> dict[str, Path] | None:
        """The cached tables' files if they check out; None if there are none, or (with a warning) if they are
        damaged."""
        d = self.cache_dir()
        if not d.is_dir():
            return None
        try:
            manifest = json.loads(read_input(d / CACHE_MANIFEST, "table cache manifest"))
            if not isinstance(manifest, dict) or manifest.get("key") != self.cache_key():
                raise ValueError("its manifest names another key")
            files = {n: d / f"{n}.parquet" for n in TABLE_NAMES}
            want = schemas()
            for n, f in files.items():
                entry = manifest["files"][n]
                if f.stat().st_size != entry["bytes"] or sha256_file(f) != entry["sha256"]:
                    raise ValueError(f"{f.name} does not match its size and sha256 in the manifest")
                if dict(pl.read_parquet_schema(f)) != dict(want[n]):
                    raise ValueError(f"{f.name} does not have the {n} table's schema")
        except (
            OSError,
            ValueError,
            KeyError,
            TypeError,
            AttributeError,
            RecursionError,
            pl.exceptions.PolarsError,
        ) as exc:
            why = getattr(exc, "strerror", None) or str(exc) or type(exc).__name__
            warnings.warn(
                f"{d}: the cached tables of {self.name} are damaged ({why}); rebuilding them from the archives",
                TableCacheWarning,
                stacklevel=3,
            )
            return None
        return files

    def _store(self, built: dict[str, pl.DataFrame]) -> dict[str, Path] | None:
        """Write the tables to the cache (atomically, the manifest last); their files, or None (with a
        warning) if the cache cannot be written."""
        d = self.cache_dir()
        try:
            d.parent.mkdir(parents=True, exist_ok=True)
            with atomic_folder(d) as tmp:
                entries = {}
                for n, df in built.items():
                    df.write_parquet(tmp / f"{n}.parquet")
                    entries[n] = {
                        "sha256": sha256_file(tmp / f"{n}.parquet"),
                        "bytes": (tmp / f"{n}.parquet").stat().st_size,
                    }
                manifest = {"key": self.cache_key(), "dataset": self.name, "files": entries}
                (tmp / CACHE_MANIFEST).write_text(canonical_json(manifest) + "\n")
        except (OSError, pl.exceptions.PolarsError) as exc:
            why = getattr(exc, "strerror", None) or exc
            warnings.warn(
                f"{d}: the tables of {self.name} could not be cached ({why}); using them from memory",
                TableCacheWarning,
                stacklevel=3,
            )
            return None
        return {n: d / f"{n}.parquet" for n in built}


def load(name_or_path: str | Path, *, cache: bool = True) -> Dataset:
    """Open a dataset: a registry name (``quick``, ``quick@1``; fetched into the cache if need be), a
    dataset folder, or a dataset ``.tar`` (unpacked into the cache, once).

    ``cache``: keep and reuse its tables as Parquet in the user cache folder (see :class:`Dataset`).

    Raises:
        DatasetError: unknown name, a damaged index, missing, altered or out-of-folder files.
    """
    p = Path(name_or_path)
    if p.is_dir():
        return Dataset(p, verify_folder(p), cache)
    if p.is_file() and p.suffix == ".tar":
        try:
            digest = sha256_file(p)
        except OSError as exc:
            raise DatasetError(f"{p} is unreadable: {exc}") from None
        root = ensure_dir(datasets_dir())
        dest = root / f"local-{digest[:16]}"
        if (dest / INDEX).is_file():
            try:
                return Dataset(dest, verify_folder(dest), cache)
            except DatasetError:
                pass  # damaged in the cache: unpack again (the copy there is replaced once the new one is good)
        unpack(p, dest)
        return Dataset(dest, read_index(dest), cache)
    if p.suffix == ".tar" or os.sep in str(name_or_path):
        raise DatasetError(f"{p}: no such dataset folder or file")
    folder = fetch(str(name_or_path))
    return Dataset(folder, verify_folder(folder), cache)
