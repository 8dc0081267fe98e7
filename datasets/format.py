"""The dataset format: build (deterministic) and open (:func:`load`), and its tables.

Verifying and unpacking a dataset on disk is :mod:`~sgim_repro.datasets.folder`'s; fetching one by name,
:mod:`~sgim_repro.datasets.registry`'s.
"""

from __future__ import annotations

import io
import os
import tarfile
from dataclasses import dataclass, field
from pathlib import Path

import polars as pl

from sgim_repro.archive.reader import Archive, ArchiveError, read_archive, read_archive_bytes
from sgim_repro.archive.tables import TABLE_NAMES, schemas, tables
from sgim_repro.config import canonical_json
from sgim_repro.runner import ARCHIVE, MANIFEST
from sgim_repro.storage import atomic_folder, atomic_open

from .folder import read_index, read_verified, sha256_bytes, sha256_file, unpack, verify_folder
from .registry import datasets_dir, ensure_dir, fetch
from .schema import FORMAT, INDEX, DatasetError, check_index, check_name, check_version, show

__all__ = ["FORMAT", "INDEX", "Dataset", "DatasetError", "build", "load", "unpack", "verify_folder"]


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
    licence: str = "CC-BY-4.0",
    force: bool = False,
) -> Path:
    """Build a dataset from run directories; ``out`` ending in ``.tar`` makes one file, else a folder.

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
        "licence": licence,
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
    """An opened, verified dataset: its index and, on first use, its runs' archives and tables."""

    path: Path
    index: dict
    _archives: list[Archive] | None = field(default=None, repr=False)
    _tables: dict[str, pl.DataFrame] = field(default_factory=dict, repr=False)

    @property
    def name(self) -> str:
        """``name@version``."""
        return f"{self.index['name']}@{self.index['version']}"

    def archives(self) -> list[Archive]:
        """The runs' archives, read (with CRCs) on first use, in the index's order; each file's sha256 is
        checked on the very bytes parsed."""
        if self._archives is None:
            listed = {e["path"]: e for e in self.index["files"]}
            out = []
            for r in self.index["runs"]:
                rel = f"{r['run']}/{ARCHIVE}"
                if rel not in listed:
                    raise DatasetError(f"{self.path}/{INDEX}: run {show(r['run'])} has no hashed {ARCHIVE}")
                blob = read_verified(self.path, listed[rel], str(self.path))  # hashed as read: no window
                try:
                    out.append(read_archive_bytes(blob, self.path / rel))
                except ArchiveError as exc:
                    raise DatasetError(str(exc)) from None
            self._archives = out
        return self._archives

    def table(self, name: str) -> pl.DataFrame:
        """One of the eight tables (see docs/record.md), built on first access."""
        if name not in TABLE_NAMES:
            raise KeyError(f"unknown table {name!r}; tables: {', '.join(TABLE_NAMES)}")
        if not self._tables:
            self._tables = tables(self.archives())
        return self._tables[name]

    def tables(self) -> dict[str, pl.DataFrame]:
        """All eight tables."""
        self.table("runs")
        return dict(self._tables)

    @staticmethod
    def schemas() -> dict[str, dict]:
        """The tables' polars schemas."""
        return schemas()


def load(name_or_path: str | Path) -> Dataset:
    """Open a dataset: a registry name (``quick``, ``quick@1``; fetched into the cache if need be), a
    dataset folder, or a dataset ``.tar`` (unpacked into the cache, once).

    Raises:
        DatasetError: unknown name, a damaged index, missing, altered or out-of-folder files.
    """
    p = Path(name_or_path)
    if p.is_dir():
        return Dataset(p, verify_folder(p))
    if p.is_file() and p.suffix == ".tar":
        try:
            digest = sha256_file(p)
        except OSError as exc:
            raise DatasetError(f"{p} is unreadable: {exc}") from None
        root = ensure_dir(datasets_dir())
        dest = root / f"local-{digest[:16]}"
        if (dest / INDEX).is_file():
            try:
                return Dataset(dest, verify_folder(dest))
            except DatasetError:
                pass  # damaged in the cache: unpack again (the copy there is replaced once the new one is good)
        unpack(p, dest)
        return Dataset(dest, read_index(dest))
    if p.suffix == ".tar" or os.sep in str(name_or_path):
        raise DatasetError(f"{p}: no such dataset folder or file")
    folder = fetch(str(name_or_path))
    return Dataset(folder, verify_folder(folder))
