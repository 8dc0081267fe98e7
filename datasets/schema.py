"""What a registry file and a ``dataset.json`` may hold, and where the paths built from them may point.

Hand-written checks, not a schema library: the two formats are small, the messages must be one line naming
the file, the entry and the field with what was expected, and the project declares no validation library.
Every check returns the value normalised (a version is always its decimal string) or raises
:class:`DatasetError`; nothing outside this module builds a path from a name, a version or a member path
that has not been through it.
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

from sgim_repro.runner import ARCHIVE

FORMAT = 1
INDEX = "dataset.json"

NAME_RE = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,99}")
VERSION_RE = re.compile(r"[1-9][0-9]{0,8}")
SHA256_RE = re.compile(r"[0-9a-f]{64}")
ENTRY_SHAPE = '{"name": ..., "version": "1", "sha256": ..., "bytes": ..., "urls": [...]}'
REGISTRY_SHAPE = '{"datasets": [' + ENTRY_SHAPE + ", ...]}"
NAME_RULE = "a name of letters, digits, '.', '_' and '-' (at most 100, starting with a letter or digit, no '..')"
VERSION_RULE = 'a positive whole number such as "1" or 1 (no sign, no leading zero, at most 9 digits)'


class DatasetError(ValueError):
    """A dataset that cannot be built, found or trusted; the message names the file and what is wrong."""

    def __init__(self, message: str) -> None:
        super().__init__(str(message).replace("\r", "\\r").replace("\n", "\\n"))  # always one line


def show(value: Any, limit: int = 60) -> str:
    """A value from outside, quoted and cut short for a message."""
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _kind(value: Any) -> str:
    return {dict: "an object", list: "a list", str: "a string", bool: "a boolean", type(None): "null"}.get(
        type(value), "a number" if isinstance(value, int | float) else type(value).__name__
    )


def is_name(value: Any) -> bool:
    return isinstance(value, str) and NAME_RE.fullmatch(value) is not None and ".." not in value


def check_name(value: Any, where: str) -> str:
    """A dataset or run name that is safe as one path component."""
    if not is_name(value):
        raise DatasetError(f"{where}: expected {NAME_RULE}, got {show(value)}")
    return value


def check_version(value: Any, where: str) -> str:
    """A version: a positive whole number, as a JSON string or number; returned as its decimal string."""
    if isinstance(value, int) and not isinstance(value, bool):
        value = str(value)
    if not (isinstance(value, str) and VERSION_RE.fullmatch(value)):
        raise DatasetError(f"{where}: expected {VERSION_RULE}, got {show(value)}")
    return value


def check_member(value: Any, where: str) -> str:
    """A relative POSIX path inside a dataset: no absolute path, no '..', '.' or empty component, no backslash."""
    ok = isinstance(value, str) and 0 < len(value) <= 1000 and "\\" not in value and "\x00" not in value
    parts = value.split("/") if ok else []
    if not ok or value.startswith("/") or any(p in ("", ".", "..") for p in parts):
        raise DatasetError(
            f"{where}: expected a relative path inside the dataset (no '/' at the start, no '..'), got {show(value)}"
        )
    return value


def confined(path: Path, folder: Path, what: str) -> Path:
    """``path`` resolved (symlinks followed), refused unless it lies strictly inside ``folder``."""
    base = Path(folder).resolve()
    p = Path(path).resolve()
    if p == base or not p.is_relative_to(base):
        raise DatasetError(f"{what}: {path} resolves to {p}, outside {folder}: refused")
    return p


def parse_json(raw: bytes, label: str) -> Any:
    """JSON from bytes that must be UTF-8; ``label`` names the file in the one-line error."""
    try:
        return json.loads(raw.decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise DatasetError(f"{label} is not UTF-8 text: {exc}") from None
    except json.JSONDecodeError as exc:
        raise DatasetError(f"{label} is not valid JSON: {exc}") from None
    except RecursionError:
        raise DatasetError(f"{label} is nested too deeply to be a registry or a dataset index") from None


def _field(obj: dict, key: str, where: str, kinds: tuple[type, ...], expected: str, *, required: bool = True) -> Any:
    if key not in obj:
        if required:
            raise DatasetError(f'{where}: field "{key}" is missing (expected {expected})')
        return None
    value = obj[key]
    if not isinstance(value, kinds) or (isinstance(value, bool) and bool not in kinds):
        raise DatasetError(f'{where}: field "{key}": expected {expected}, got {_kind(value)} {show(value)}')
    return value


def _count(obj: dict, key: str, where: str, minimum: int) -> int:
    value = _field(obj, key, where, (int,), f"a whole number >= {minimum}")
    if value < minimum:
        raise DatasetError(f'{where}: field "{key}": expected a whole number >= {minimum}, got {value}')
    return value


def _sha256(obj: dict, where: str) -> str:
    value = _field(obj, "sha256", where, (str,), "64 lowercase hex digits")
    if not SHA256_RE.fullmatch(value):
        raise DatasetError(f'{where}: field "sha256": expected 64 lowercase hex digits, got {show(value)}')
    return value


def _entry_where(file: str, i: int, e: Any) -> str:
    name = e.get("name") if isinstance(e, dict) else None
    return f"registry file {file}: entry {i}" + (f" ({show(name)})" if isinstance(name, str) else "")


def check_registry(data: Any, file: str) -> list[dict]:
    """The entries of one parsed registry file, checked and normalised.

    Only the documented shape is read: an object whose ``datasets`` is a list of entries. A bare list or a
    bare entry is refused with a message showing that shape (a file meaning something else by the same
    JSON would be read wrongly in silence otherwise). Keys this version does not know are ignored.
    """
    if not isinstance(data, dict):
        raise DatasetError(f"registry file {file}: expected an object {REGISTRY_SHAPE}, got {_kind(data)}")
    if "datasets" not in data:
        hint = ' (this looks like one entry: wrap it in {"datasets": [...]})' if "name" in data else ""
        raise DatasetError(f'registry file {file}: field "datasets" is missing{hint}; expected {REGISTRY_SHAPE}')
    entries = data["datasets"]
    if not isinstance(entries, list):
        raise DatasetError(f'registry file {file}: field "datasets": expected a list of entries, got {_kind(entries)}')
    out = []
    for i, e in enumerate(entries):
        where = _entry_where(file, i, e)
        if not isinstance(e, dict):
            raise DatasetError(f"{where}: expected an object {ENTRY_SHAPE}, got {_kind(e)} {show(e)}")
        name = check_name(_field(e, "name", where, (str,), NAME_RULE), f'{where}: field "name"')
        version = check_version(_field(e, "version", where, (str, int), VERSION_RULE), f'{where}: field "version"')
        sha = _sha256(e, where)
        size = _count(e, "bytes", where, 1)
        urls = _field(e, "urls", where, (list,), "a non-empty list of URLs")
        if not urls:
            raise DatasetError(f'{where}: field "urls": expected a non-empty list of URLs, got []')
        for j, u in enumerate(urls):
            if not isinstance(u, str) or not u.strip():
                raise DatasetError(f'{where}: field "urls"[{j}]: expected a URL or path, got {_kind(u)} {show(u)}')
            if u.startswith("package:") and not is_name(u.removeprefix("package:")):
                raise DatasetError(
                    f'{where}: field "urls"[{j}]: expected package:FILE with a plain file name, got {show(u)}'
                )
        for key in ("description", "licence"):
            _field(e, key, where, (str,), "a string", required=False)
        out.append(dict(e, name=name, version=version, sha256=sha, bytes=size, urls=list(urls)))
    return out


def check_index(index: Any, file: str) -> dict:
    """A parsed ``dataset.json``, checked and normalised: format, name, version, runs and files.

    Every run's ``RUN/events.mcap`` must be listed in ``files`` (so only hashed files are read), paths are
    relative and confined (no '..', not absolute), no path is listed twice, ``dataset.json`` lists no hash of
    itself.
    """
    if not isinstance(index, dict):
        raise DatasetError(f"{file}: expected a JSON object (a dataset index), got {_kind(index)}")
    if "format" not in index:
        raise DatasetError(f'{file}: field "format" is missing (this sgim-repro reads format {FORMAT})')
    fmt = index["format"]
    if not (isinstance(fmt, int) and not isinstance(fmt, bool)) or fmt != FORMAT:
        raise DatasetError(f'{file}: field "format": {show(fmt)}, this sgim-repro reads format {FORMAT}')
    check_name(_field(index, "name", file, (str,), NAME_RULE), f'{file}: field "name"')
    version = check_version(_field(index, "version", file, (str, int), VERSION_RULE), f'{file}: field "version"')
    for key in ("description", "licence"):
        _field(index, key, file, (str,), "a string", required=False)
    for key in ("protocol", "configs"):
        _field(index, key, file, (dict,), "an object", required=False)
    files = _field(index, "files", file, (list,), 'a list of {"path", "sha256", "bytes"}')
    listed: dict[str, dict] = {}
    for i, f in enumerate(files):
        where = f"{file}: files[{i}]"
        if not isinstance(f, dict):
            raise DatasetError(f'{where}: expected an object {{"path", "sha256", "bytes"}}, got {_kind(f)} {show(f)}')
        path = check_member(_field(f, "path", where, (str,), "a relative path"), f'{where}: field "path"')
        where = f"{where} ({show(path)})"
        if path == INDEX:
            raise DatasetError(f"{where}: {INDEX} cannot list a hash of itself")
        if path in listed:
            raise DatasetError(f"{where}: the path is listed twice")
        if any(path.startswith(p + "/") or p.startswith(path + "/") for p in listed):
            raise DatasetError(f"{where}: a file cannot also be a folder of another listed file")
        listed[path] = {"path": path, "sha256": _sha256(f, where), "bytes": _count(f, "bytes", where, 0)}
    runs = _field(index, "runs", file, (list,), "a non-empty list of runs")
    if not runs:
        raise DatasetError(f'{file}: field "runs": expected a non-empty list of runs, got []')
    seen: set[str] = set()
    for i, r in enumerate(runs):
        where = f"{file}: runs[{i}]"
        if not isinstance(r, dict):
            raise DatasetError(f'{where}: expected an object {{"run", "algorithm", "seed", ...}}, got {_kind(r)}')
        rid = check_name(_field(r, "run", where, (str,), NAME_RULE), f'{where}: field "run"')
        where = f"{where} ({show(rid)})"
        if rid in seen:
            raise DatasetError(f"{where}: the run is listed twice")
        seen.add(rid)
        _field(r, "algorithm", where, (str,), "a string")
        _count(r, "seed", where, 0)
        _field(r, "config_hash", where, (str,), "a string", required=False)
        if f"{rid}/{ARCHIVE}" not in listed:
            raise DatasetError(f'{where}: {rid}/{ARCHIVE} is not among "files": only hashed files are read')
    return dict(index, version=version, files=list(listed.values()))


def member_path(name: str, where: str) -> str:
    """A tar member's name as the index lists it (leading './' dropped, '.' for the top folder), checked."""
    if name.startswith("/"):
        return check_member(name, where)
    while name.startswith("./"):
        name = name[2:]
    name = name.rstrip("/")
    return "." if name in ("", ".") else check_member(name, where)
