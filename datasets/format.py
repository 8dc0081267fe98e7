"""The dataset format: build (deterministic), verify, open, and its tables."""

from __future__ import annotations

import hashlib
import io
import os
import shutil
import tarfile
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import polars as pl

from sgim_repro.archive.reader import Archive, ArchiveError, read_archive, read_archive_bytes
from sgim_repro.archive.tables import TABLE_NAMES, schemas, tables
from sgim_repro.config import canonical_json
from sgim_repro.runner import ARCHIVE, MANIFEST

from .schema import (
    FORMAT,
    INDEX,
    DatasetError,
    check_index,
    check_name,
    check_version,
    confined,
    member_path,
    parse_json,
    show,
)

__all__ = ["FORMAT", "INDEX", "Dataset", "DatasetError", "build", "load", "unpack", "verify_folder"]


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def sha256_file(p: Path) -> str:
    """The sha256 of a file, read in chunks."""
    h = hashlib.sha256()
    with open(p, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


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


def _install(tmp: Path, dest: Path) -> None:
    """Move the complete folder ``tmp`` to ``dest``; a folder (or link) already there is set aside first and
    removed only once ``tmp`` is in place (put back if the move fails)."""
    if not (dest.exists() or dest.is_symlink()):
        os.replace(tmp, dest)
        return
    aside = Path(tempfile.mkdtemp(dir=dest.parent, prefix=f".{dest.name}.old."))
    try:
        os.replace(dest, aside / "old")
    except BaseException:
        aside.rmdir()
        raise
    try:
        os.replace(tmp, dest)
    except BaseException:
        os.replace(aside / "old", dest)  # should this fail too, the old copy stays in ``aside``, not deleted
        aside.rmdir()
        raise
    shutil.rmtree(aside, ignore_errors=True)  # unlinks a link, never follows it


def _write_tar(files: dict[str, bytes], out: Path) -> None:
    fd, tmp = tempfile.mkstemp(dir=out.parent, prefix=f".{out.name}.")
    try:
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
        os.replace(tmp, out)
    finally:
        Path(tmp).unlink(missing_ok=True)  # gone already when it was moved into place


def _write_folder(files: dict[str, bytes], out: Path) -> None:
    tmpd = Path(tempfile.mkdtemp(dir=out.parent, prefix=f".{out.name}."))
    try:
        for p, b in files.items():
            (tmpd / p).parent.mkdir(parents=True, exist_ok=True)
            (tmpd / p).write_bytes(b)
        _install(tmpd, out)
    finally:
        shutil.rmtree(tmpd, ignore_errors=True)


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
        "files": [{"path": p, "sha256": _sha256(b), "bytes": len(b)} for p, b in sorted(files.items())],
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


def _read_index(folder: Path, label: str | None = None) -> dict:
    """``folder``'s checked ``dataset.json``; ``label`` names the folder in messages (default: its path)."""
    base = label or str(folder)
    f = folder / INDEX
    if not f.is_file():
        raise DatasetError(f"{base} is not a dataset: no {INDEX}")
    confined(f, folder, f"{base}/{INDEX}")
    try:
        raw = f.read_bytes()
    except OSError as exc:
        raise DatasetError(f"{base}/{INDEX} is unreadable: {exc}") from None
    return check_index(parse_json(raw, f"{base}/{INDEX}"), f"{base}/{INDEX}")


def _listed_file(folder: Path, entry: dict, base: str) -> Path:
    """The file an index entry names, confined to ``folder`` (a link out of it is refused), present."""
    rel = entry["path"]
    p = confined(folder / rel, folder, f"{base}/{INDEX} lists {rel}, which")
    if not p.is_file():
        why = "is not a regular file" if p.exists() else "is missing"
        raise DatasetError(f"{base}/{INDEX} lists {rel}, which {why}")
    return p


def _altered(base: str, rel: str) -> DatasetError:
    return DatasetError(f"{base}/{rel} does not match its sha256 in {INDEX}: the dataset is altered or damaged")


def _read_verified(folder: Path, entry: dict, base: str) -> bytes:
    """The bytes of one listed file, returned only if their size and sha256 are the index's."""
    p = _listed_file(folder, entry, base)
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise DatasetError(f"{base}/{entry['path']} is unreadable: {exc}") from None
    if len(data) != entry["bytes"] or _sha256(data) != entry["sha256"]:
        raise _altered(base, entry["path"])
    return data


def verify_folder(folder: Path, label: str | None = None) -> dict:
    """Check every file a dataset folder lists (presence, size, sha256); return its checked index.

    ``label`` names the folder in messages (an archive being unpacked, rather than its temporary folder).

    Raises:
        DatasetError: a ``dataset.json`` of the wrong shape, or naming the first missing, altered or
            out-of-folder file.
    """
    folder = Path(folder)
    base = label or str(folder)
    index = _read_index(folder, base)
    for entry in index["files"]:
        p = _listed_file(folder, entry, base)
        try:
            ok = p.stat().st_size == entry["bytes"] and sha256_file(p) == entry["sha256"]
        except OSError as exc:
            raise DatasetError(f"{base}/{entry['path']} is unreadable: {exc}") from None
        if not ok:
            raise _altered(base, entry["path"])
    return index


def _checked_members(tar: tarfile.TarFile, label: str) -> list[tarfile.TarInfo]:
    """The members to extract: the index and the regular files it lists (with their sizes), folders.

    Anything else (a link, a device, a member not listed, one listed twice, an unsafe name) is refused
    before a byte is written.
    """
    members = tar.getmembers()
    found = [m for m in members if member_path(m.name, f"{label}: member {show(m.name)}") == INDEX]
    if len(found) != 1:
        raise DatasetError(f"{label} is not a dataset archive: it holds {len(found)} {INDEX}, expected 1")
    if not found[0].isfile():
        raise DatasetError(f"{label} is not a dataset archive: its {INDEX} is not a regular file")
    f = tar.extractfile(found[0])
    raw = f.read() if f is not None else b""
    if len(raw) != found[0].size:
        raise DatasetError(f"{label} is truncated: its {INDEX} ends early")
    index = check_index(parse_json(raw, f"{label}/{INDEX}"), f"{label}/{INDEX}")
    listed = {e["path"]: e for e in index["files"]}
    keep, seen = [], set()
    for m in members:
        where = f"{label}: member {show(m.name)}"
        path = member_path(m.name, where)
        if m.isdir():
            if path != ".":
                keep.append(m)
            continue
        if not m.isfile():
            kind = "link" if m.issym() or m.islnk() else "special file"
            raise DatasetError(f"{where} is a {kind}: a dataset archive holds regular files only")
        if path in seen:
            raise DatasetError(f"{where} appears twice")
        seen.add(path)
        if path != INDEX:
            if path not in listed:
                raise DatasetError(f"{where} is not among the files of its {INDEX}: only hashed files are unpacked")
            if m.size != listed[path]["bytes"]:
                raise DatasetError(f"{where} has {m.size} bytes, its {INDEX} says {listed[path]['bytes']}")
        keep.append(m)
    return keep


def unpack(tar_path: Path, dest: Path) -> Path:
    """Extract a dataset .tar (uncompressed) into ``dest``, verify it, then move it into place; return ``dest``.

    Only the index and the files it lists are extracted (checked by name, type and size first, then by
    sha256). On any error nothing is left: the temporary folder beside ``dest`` is removed, and a folder
    already at ``dest`` is untouched.
    """
    tar_path, dest = Path(tar_path), Path(dest)
    label = str(tar_path)
    check_name(dest.name, f"{dest}: the dataset folder name")
    confined(dest, dest.parent, "the dataset folder")
    try:
        tmp = Path(tempfile.mkdtemp(dir=dest.parent, prefix=f".{dest.name}."))
    except OSError as exc:
        raise DatasetError(f"{dest.parent}: cannot unpack a dataset there: {exc}") from None
    try:
        with tarfile.open(tar_path, mode="r:") as tar:
            tar.extractall(tmp, members=_checked_members(tar, label), filter="data")
        verify_folder(tmp, label)
        _install(tmp, dest)
    except (tarfile.TarError, EOFError, OSError) as exc:
        raise DatasetError(f"{tar_path} is not a readable dataset archive: {exc}") from None
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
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
        """The runs' archives, read (with CRCs) on first use, in the index's order; each file's sha256 is
        checked on the very bytes parsed."""
        if self._archives is None:
            listed = {e["path"]: e for e in self.index["files"]}
            out = []
            for r in self.index["runs"]:
                rel = f"{r['run']}/{ARCHIVE}"
                if rel not in listed:
                    raise DatasetError(f"{self.path}/{INDEX}: run {show(r['run'])} has no hashed {ARCHIVE}")
                blob = _read_verified(self.path, listed[rel], str(self.path))  # hashed as read: no window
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
    from .registry import datasets_dir, ensure_dir, fetch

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
        return Dataset(dest, _read_index(dest))
    if p.suffix == ".tar" or os.sep in str(name_or_path):
        raise DatasetError(f"{p}: no such dataset folder or file")
    folder = fetch(str(name_or_path))
    return Dataset(folder, verify_folder(folder))
