"""A dataset on disk: its checked index, every listed file verified, and a dataset ``.tar`` unpacked safely.

The layer below both :mod:`~sgim_repro.datasets.format` (build, open) and
:mod:`~sgim_repro.datasets.registry` (fetch): it reads a dataset, never builds or fetches one.
"""

from __future__ import annotations

import hashlib
import shutil
import tarfile
from pathlib import Path

from sgim_repro.storage import replace_folder, staging_folder

from .schema import INDEX, DatasetError, check_index, check_name, confined, member_path, parse_json, show

__all__ = ["read_index", "read_verified", "sha256_bytes", "sha256_file", "unpack", "verify_folder"]


def sha256_bytes(data: bytes) -> str:
    """The sha256 of ``data`` (64 hex digits)."""
    return hashlib.sha256(data).hexdigest()


def sha256_file(p: Path) -> str:
    """The sha256 of a file, read in chunks."""
    h = hashlib.sha256()
    with open(p, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def read_index(folder: Path, label: str | None = None) -> dict:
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


def read_verified(folder: Path, entry: dict, base: str) -> bytes:
    """The bytes of one listed file, returned only if their size and sha256 are the index's."""
    p = _listed_file(folder, entry, base)
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise DatasetError(f"{base}/{entry['path']} is unreadable: {exc}") from None
    if len(data) != entry["bytes"] or sha256_bytes(data) != entry["sha256"]:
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
    index = read_index(folder, base)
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
        tmp = staging_folder(dest)
    except OSError as exc:
        raise DatasetError(f"{dest.parent}: cannot unpack a dataset there: {exc}") from None
    try:
        with tarfile.open(tar_path, mode="r:") as tar:
            tar.extractall(tmp, members=_checked_members(tar, label), filter="data")
        verify_folder(tmp, label)
        replace_folder(tmp, dest)
    except (tarfile.TarError, EOFError, OSError) as exc:
        raise DatasetError(f"{tar_path} is not a readable dataset archive: {exc}") from None
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return dest
