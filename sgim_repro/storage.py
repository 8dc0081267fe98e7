"""Files written whole or not at all, and the user cache folder: the one place for both.

Every write here goes to a temporary *beside* its target (so the final rename stays on one filesystem) and
is moved into place with :func:`os.replace`, atomic on POSIX and Windows: a reader sees the old content
or the new, never a half-written file. On any exception (``KeyboardInterrupt`` included) the temporary is
removed and whatever was at the target is left as it was. Nothing is fsynced: this guards against a
process that fails or is killed mid-write, not against a power loss.

Temporaries are named ``.<target name>.<random>.tmp`` (files) and ``.<target name>.<random>`` (folders),
so a listing shows whose they are and tools that skip dot-files skip them.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

from .config import canonical_json

__all__ = [
    "atomic_folder",
    "atomic_open",
    "replace_folder",
    "staging_folder",
    "user_cache_dir",
    "write_bytes_atomic",
    "write_json_atomic",
]


def user_cache_dir() -> Path:
    """The user cache directory of sgim-repro (``$XDG_CACHE_HOME/sgim-repro``, default ``~/.cache/sgim-repro``).

    Its subfolders: ``world`` (world data built for non-default configs), ``runs`` (the run cache),
    ``datasets`` (fetched and unpacked datasets). Not created here.
    """
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "sgim-repro"


@contextlib.contextmanager
def atomic_open(path: Path, *, mode: int = 0o644, temp: str | None = None) -> Iterator[IO[bytes]]:
    """A binary file for ``path``'s new content, moved into place when the ``with`` block ends normally.

    Args:
        path: the file to write; its folder must exist. A file already there is replaced.
        mode: permission bits of the new file.
        temp: the temporary's name in ``path``'s folder (default: a fresh unique one). A fixed name lets a
            cleaner recognise a leftover; it is truncated if present, so give one only where a single
            process writes ``path``.

    Raises:
        OSError: the temporary cannot be made or written, or the rename fails (``path`` is then untouched
            and the temporary gone). Exceptions raised in the block propagate the same way.
    """
    path = Path(path)
    if temp is None:
        fd, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
        tmp = Path(name)
        f = os.fdopen(fd, "wb")
    else:
        tmp = path.parent / temp
        f = open(tmp, "wb")  # noqa: SIM115 - closed below, before the rename
    try:
        try:
            with f:
                yield f
            os.chmod(tmp, mode)
            os.replace(tmp, path)
        except OSError as exc:
            if exc.filename is None:  # "No space left on device" names no file of itself
                raise OSError(exc.errno, f"{exc.strerror or exc} (writing {path})") from None
            raise
    finally:
        tmp.unlink(missing_ok=True)  # gone already when it was moved into place


def write_bytes_atomic(path: Path, data: bytes, *, mode: int = 0o644, temp: str | None = None) -> None:
    """Write ``data`` to ``path`` via a temporary beside it and a rename (see :func:`atomic_open`)."""
    with atomic_open(path, mode=mode, temp=temp) as f:
        f.write(data)


def write_json_atomic(path: Path, obj: Any) -> None:
    """Write canonical JSON (sorted keys, no spaces) and a newline to ``path``, atomically; its folder is
    created if need be."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_bytes_atomic(path, (canonical_json(obj) + "\n").encode())


def staging_folder(dest: Path) -> Path:
    """A new empty folder beside ``dest`` (``.<name>.<random>``) to build ``dest``'s content in.

    Raises:
        OSError: ``dest``'s folder does not exist or is not writable.
    """
    dest = Path(dest)
    return Path(tempfile.mkdtemp(dir=dest.parent, prefix=f".{dest.name}."))


def replace_folder(tmp: Path, dest: Path) -> None:
    """Move the complete folder ``tmp`` to ``dest``.

    A folder (or link) already at ``dest`` is first set aside beside it, and removed only once ``tmp`` is in
    place; if that move fails, the old one is put back (should that fail too, it stays in the
    ``.<name>.old.<random>`` folder beside ``dest``, never deleted). A link at ``dest`` is unlinked, never
    followed.

    Raises:
        OSError: a move failed; ``dest`` holds what it held before.
    """
    tmp, dest = Path(tmp), Path(dest)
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
        os.replace(aside / "old", dest)
        aside.rmdir()
        raise
    shutil.rmtree(aside, ignore_errors=True)  # unlinks a link, never follows it


@contextlib.contextmanager
def atomic_folder(dest: Path) -> Iterator[Path]:
    """A staging folder for ``dest``'s content, put in place with :func:`replace_folder` when the ``with``
    block ends normally; removed in every case."""
    tmp = staging_folder(dest)
    try:
        yield tmp
        replace_folder(tmp, dest)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
