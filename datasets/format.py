"""The dataset format: build (deterministic), verify, open, and its tables."""

from __future__ import annotations

import hashlib
import io
import json
import os
import shutil
import tarfile
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import polars as pl

from sgim_repro.archive.reader import Archive, ArchiveError, read_archive
from sgim_repro.archive.tables import TABLE_NAMES, schemas, tables
from sgim_repro.config import canonical_json
from sgim_repro.runner import ARCHIVE, MANIFEST

FORMAT = 1
INDEX = "dataset.json"


class DatasetError(ValueError):
    """A dataset that cannot be built, found or trusted; the message names the file and what is wrong."""


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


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
        DatasetError: a run that is incomplete or unreadable, two runs with the same name, or ``out``
            exists without ``force``.
    """
    out = Path(out)
    if out.exists() and not force:
        raise DatasetError(f"{out} exists; pass --force to overwrite it")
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
        rid = f"{st.algorithm}-s{st.seed}"
        if f"{rid}/{ARCHIVE}" in files:
            raise DatasetError(f"two runs named {rid} (from {d}): a dataset holds one run per algorithm and seed")
        for fname in (ARCHIVE, MANIFEST):
            if (d / fname).is_file():
                files[f"{rid}/{fname}"] = (d / fname).read_bytes()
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
        "files": [{"path": p, "sha256": _sha256(b), "bytes": len(b)} for p, b in sorted(files.items())],
    }
    files[INDEX] = (canonical_json(index) + "\n").encode()
    out.parent.mkdir(
        parents=True, exist_ok=True
    )  # temporaries beside the target: the final rename stays on one filesystem
    if out.suffix == ".tar":
        fd, tmp = tempfile.mkstemp(dir=out.parent, prefix=f".{out.name}.")
        with os.fdopen(fd, "wb") as f, tarfile.open(fileobj=f, mode="w", format=tarfile.GNU_FORMAT) as tar:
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
        os.chmod(tmp, 0o644)
        if out.exists():
            out.unlink()
        os.replace(tmp, out)
    else:
        tmpd = Path(tempfile.mkdtemp(dir=out.parent, prefix=f".{out.name}."))
        for p, b in files.items():
            (tmpd / p).parent.mkdir(parents=True, exist_ok=True)
            (tmpd / p).write_bytes(b)
        if out.exists():
            shutil.rmtree(out)
        os.replace(tmpd, out)
    return out


def _read_index(folder: Path) -> dict:
    f = folder / INDEX
    if not f.is_file():
        raise DatasetError(f"{folder} is not a dataset: no {INDEX}")
    try:
        index = json.loads(f.read_text())
    except json.JSONDecodeError as exc:
        raise DatasetError(f"{f} is not valid JSON: {exc}") from None
    if index.get("format") != FORMAT:
        raise DatasetError(f"{f}: format {index.get('format')!r}, this sgim-repro reads format {FORMAT}")
    return index


def verify_folder(folder: Path) -> dict:
    """Check every file a dataset folder lists (presence, size, sha256); return its index.

    Raises:
        DatasetError: naming the first missing or altered file.
    """
    index = _read_index(folder)
    for entry in index["files"]:
        p = folder / entry["path"]
        if not p.is_file():
            raise DatasetError(f"{folder}/{INDEX} lists {entry['path']}, which is missing")
        data = p.read_bytes()
        if len(data) != entry["bytes"] or _sha256(data) != entry["sha256"]:
            raise DatasetError(f"{p} does not match its sha256 in {INDEX}: the dataset is altered or damaged")
    return index


def unpack(tar_path: Path, dest: Path) -> Path:
    """Extract a dataset .tar into ``dest`` (atomically), verify it, return ``dest``."""
    tmp = Path(tempfile.mkdtemp(dir=dest.parent, prefix=f".{dest.name}."))
    try:
        with tarfile.open(tar_path) as tar:
            tar.extractall(tmp, filter="data")
        verify_folder(tmp)
        if dest.exists():
            shutil.rmtree(dest)
        os.replace(tmp, dest)
    except (tarfile.TarError, OSError) as exc:
        shutil.rmtree(tmp, ignore_errors=True)
        raise DatasetError(f"{tar_path} is not a readable dataset archive: {exc}") from None
    except DatasetError:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return dest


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
        """The runs' archives, read (with CRCs) on first use, in the index's order."""
        if self._archives is None:
            self._archives = [read_archive(self.path / r["run"] / ARCHIVE) for r in self.index["runs"]]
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
    dataset folder, or a dataset ``.tar``.

    Raises:
        DatasetError: unknown name, missing or altered files.
    """
    from .registry import fetch

    p = Path(name_or_path)
    if p.is_dir():
        return Dataset(p, verify_folder(p))
    if p.is_file() and p.suffix == ".tar":
        from sgim_repro.env.world import user_cache_dir

        dest = user_cache_dir() / "datasets" / f"local-{_sha256(p.read_bytes())[:16]}"
        dest.parent.mkdir(parents=True, exist_ok=True)
        if not (dest / INDEX).is_file():
            unpack(p, dest)
        return Dataset(dest, verify_folder(dest))
    if p.suffix == ".tar" or os.sep in str(name_or_path):
        raise DatasetError(f"{p}: no such dataset folder or file")
    folder = fetch(str(name_or_path))
    return Dataset(folder, verify_folder(folder))
