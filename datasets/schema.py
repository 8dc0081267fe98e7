"""What a registry file and a ``dataset.json`` may hold, and where the paths built from them may point.

The two shapes are declared as :mod:`msgspec` structs (types, required and optional fields, ranges, the
sha256 pattern) and checked with :func:`msgspec.convert`; its error (``Expected `int` >= 1 - at
`$.datasets[0].bytes```) is re-raised as one line naming the file, with the offending value. What a struct
cannot say stays code: the name, version and member-path rules (their messages spell the rule out), and
the rules across fields (no path listed twice, every run's archive hashed). Keys neither shape declares
are ignored, as before. Every check returns the value normalised (a version is always its decimal string)
or raises :class:`DatasetError`; nothing outside this module builds a path from a name, a version or a
member path that has not been through it.
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Annotated, Any

import msgspec

from sgim_repro.run_dirs import ARCHIVE

FORMAT = 1
INDEX = "dataset.json"

NAME_RE = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,99}")
VERSION_RE = re.compile(r"[1-9][0-9]{0,8}")
ENTRY_SHAPE = '{"name": ..., "version": "1", "sha256": ..., "bytes": ..., "urls": [...]}'
REGISTRY_SHAPE = '{"datasets": [' + ENTRY_SHAPE + ", ...]}"
INDEX_SHAPE = '{"format": 1, "name": ..., "version": ..., "files": [{"path", "sha256", "bytes"}, ...], "runs": [...]}'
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


Sha256 = Annotated[str, msgspec.Meta(pattern="^[0-9a-f]{64}$")]
Count = Annotated[int, msgspec.Meta(ge=0)]
Version = str | int  # a whole number, as a string or a number: check_version normalises it


class Entry(msgspec.Struct):
    """One registry entry: a dataset ``.tar``, its size and hash, and where to get it."""

    name: str
    version: Version
    sha256: Sha256
    bytes: Annotated[int, msgspec.Meta(ge=1)]
    urls: Annotated[list[Annotated[str, msgspec.Meta(pattern=r"\S")]], msgspec.Meta(min_length=1)]
    description: str = ""
    licence: str = ""


class Registry(msgspec.Struct):
    """A registry file."""

    datasets: list[Entry]


class File(msgspec.Struct):
    """A file of a dataset, as its ``dataset.json`` lists it."""

    path: str
    sha256: Sha256
    bytes: Count


class Run(msgspec.Struct):
    """A run of a dataset."""

    run: str
    algorithm: str
    seed: Count
    config_hash: str = ""


class Index(msgspec.Struct):
    """A ``dataset.json`` (its ``format`` is checked first, in :func:`check_index`)."""

    format: int
    name: str
    version: Version
    files: list[File]
    runs: Annotated[list[Run], msgspec.Meta(min_length=1)]
    description: str = ""
    licence: str = ""
    protocol: dict[str, Any] = {}
    configs: dict[str, Any] = {}


_STEP = re.compile(r"\.([^.\[]+)|\[(\d+)\]")


def _at(data: Any, path: str) -> Any:
    """The value at a msgspec error path (``$.datasets[0].name``) in ``data``; ``...`` if there is none."""
    for key, i in _STEP.findall(path):
        try:
            data = data[key] if key else data[int(i)]
        except (KeyError, IndexError, TypeError):
            return ...
    return data


def _convert(data: Any, shape: type, label: str, expected: str) -> Any:
    """``data`` as a ``shape`` struct, else a one-line :class:`DatasetError`: ``label``, msgspec's error (what
    was expected, where), the registry entry's name, the value found there (a string or a number) and, when
    the whole document is of another shape, ``expected``."""
    try:
        return msgspec.convert(data, shape)
    except msgspec.ValidationError as exc:
        text, _, at = str(exc).partition(" - at `")
        at = at.removesuffix("`")
        msg = label
        entry = _at(data, m.group(0)) if (m := re.match(r"\$\.datasets\[(\d+)\]", at)) else None
        if isinstance(entry, dict) and isinstance(entry.get("name"), str):
            msg += f": entry {m.group(1)} ({show(entry['name'])})"
        msg += f": {text}" + (f" - at `{at}`" if at else "")
        value = _at(data, at)
        if isinstance(value, str | int | float) and not isinstance(value, bool):  # null, true: msgspec says
            msg += f", found {show(value)}"
        if not at:
            if shape is Registry and isinstance(data, dict) and "name" in data and "datasets" not in data:
                msg += ' (this looks like one entry: wrap it in {"datasets": [...]})'
            msg += f"; the shape is {expected}"
        raise DatasetError(msg) from None


def check_registry(data: Any, file: str) -> list[dict]:
    """The entries of one parsed registry file, checked and normalised.

    Only the documented shape is read: an object whose ``datasets`` is a list of entries. A bare list or a
    bare entry is refused with a message showing that shape (a file meaning something else by the same
    JSON would be read wrongly in silence otherwise). Keys this version does not know are ignored.
    """
    reg = _convert(data, Registry, f"registry file {file}", REGISTRY_SHAPE)
    out = []
    for i, (raw, e) in enumerate(zip(data["datasets"], reg.datasets, strict=True)):
        where = f"registry file {file}: entry {i} ({show(e.name)})"
        name = check_name(e.name, f'{where}: field "name"')
        version = check_version(e.version, f'{where}: field "version"')
        for j, u in enumerate(e.urls):
            if u.startswith("package:") and not is_name(u.removeprefix("package:")):
                raise DatasetError(
                    f'{where}: field "urls"[{j}]: expected package:FILE with a plain file name, got {show(u)}'
                )
        out.append(dict(raw, name=name, version=version, urls=list(e.urls)))
    return out


def check_index(index: Any, file: str) -> dict:
    """A parsed ``dataset.json``, checked and normalised: format, name, version, runs and files.

    Every run's ``RUN/events.mcap`` must be listed in ``files`` (so only hashed files are read), paths are
    relative and confined (no '..', not absolute), no path is listed twice, ``dataset.json`` lists no hash of
    itself.
    """
    if isinstance(index, dict):  # the format first: another format may have another shape
        if "format" not in index:
            raise DatasetError(f'{file}: field "format" is missing (this sgim-repro reads format {FORMAT})')
        fmt = index["format"]
        if not (isinstance(fmt, int) and not isinstance(fmt, bool)) or fmt != FORMAT:
            raise DatasetError(f'{file}: field "format": {show(fmt)}, this sgim-repro reads format {FORMAT}')
    idx = _convert(index, Index, file, INDEX_SHAPE)
    check_name(idx.name, f'{file}: field "name"')
    version = check_version(idx.version, f'{file}: field "version"')
    listed: dict[str, dict] = {}
    for i, f in enumerate(idx.files):
        path = check_member(f.path, f'{file}: files[{i}]: field "path"')
        where = f"{file}: files[{i}] ({show(path)})"
        if path == INDEX:
            raise DatasetError(f"{where}: {INDEX} cannot list a hash of itself")
        if path in listed:
            raise DatasetError(f"{where}: the path is listed twice")
        if any(path.startswith(p + "/") or p.startswith(path + "/") for p in listed):
            raise DatasetError(f"{where}: a file cannot also be a folder of another listed file")
        listed[path] = {"path": path, "sha256": f.sha256, "bytes": f.bytes}
    seen: set[str] = set()
    for i, r in enumerate(idx.runs):
        rid = check_name(r.run, f'{file}: runs[{i}]: field "run"')
        where = f"{file}: runs[{i}] ({show(rid)})"
        if rid in seen:
            raise DatasetError(f"{where}: the run is listed twice")
        seen.add(rid)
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
