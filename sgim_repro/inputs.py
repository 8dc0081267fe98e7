"""Bounded reads of the files and values a user or a download hands the tool (docs/reliability.md).

Every config, sweep, registry and manifest file is read through :func:`read_input`: a regular file of at most
:data:`MAX_INPUT_BYTES` (a FIFO, a device or a folder is refused before it is opened, so nothing blocks or
grows without bound), the error one line naming the file. Seed lists go through :func:`parse_seed_list`,
bounded by :data:`MAX_SEEDS` before any list is built.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

#: The largest config, sweep, registry or manifest file read (bytes): far above any real one.
MAX_INPUT_BYTES = 16 << 20
#: The most seeds one option or sweep may list (a study of 46 seeds x 10 algorithms is 460 runs).
MAX_SEEDS = 10_000


class InputError(ValueError):
    """A file or value handed to the tool that it will not read: the message names it and what was expected."""


def read_input(path: str | Path, what: str, limit: int = MAX_INPUT_BYTES) -> bytes:
    """The bytes of ``path``, a regular file of at most ``limit`` bytes; ``what`` names it in errors.

    Raises:
        InputError: missing, unreadable, not a regular file (FIFO, device, folder) or larger than ``limit``.
    """
    p = Path(path)
    try:
        st = os.stat(p)
    except FileNotFoundError:
        raise InputError(f"{what} {p} does not exist") from None
    except OSError as exc:
        raise InputError(f"{what} {p} is unreadable: {exc.strerror or exc}") from None
    if not stat.S_ISREG(st.st_mode):
        kind = (
            "a folder" if stat.S_ISDIR(st.st_mode) else "a FIFO" if stat.S_ISFIFO(st.st_mode) else "a device or socket"
        )
        raise InputError(f"{what} {p} is {kind}, not a regular file: refused")
    if st.st_size > limit:
        raise InputError(f"{what} {p} is {st.st_size:,} bytes; files of at most {limit:,} bytes are read")
    try:
        with open(p, "rb") as f:
            data = f.read(limit + 1)
    except OSError as exc:
        raise InputError(f"{what} {p} is unreadable: {exc.strerror or exc}") from None
    if len(data) > limit:  # it grew since the stat
        raise InputError(f"{what} {p} is over {limit:,} bytes; files of at most {limit:,} bytes are read")
    return data


def parse_seeds(text: str) -> list[int]:
    """``"0-9"`` -> 0..9, ``"0,3,5"`` -> [0, 3, 5], ``"2"`` -> [2]; a clear error otherwise."""
    seeds: list[int] = []
    try:
        for part in text.split(","):
            part = part.strip()
            if "-" in part:
                a, b = part.split("-", 1)
                lo, hi = int(a), int(b)
                if hi < lo:
                    raise ValueError
                seeds.extend(range(lo, hi + 1))
            else:
                seeds.append(int(part))
    except ValueError:
        raise ValueError(f"seeds must look like 0-9 or 0,3,5 (non-negative integers), got {text!r}") from None
    if any(s < 0 for s in seeds) or not seeds:
        raise ValueError(f"seeds must be non-negative integers, got {text!r}")
    return sorted(set(seeds))


def parse_seed_list(value, what: str = "seeds") -> list[int]:
    """Seeds from ``"0-9"``, ``"0,3,5"`` or a list of integers, at most :data:`MAX_SEEDS` of them, sorted and
    distinct.

    Raises:
        InputError: another type, a malformed or negative entry, or more than :data:`MAX_SEEDS` seeds.
    """
    if isinstance(value, (list, tuple)):
        if not all(isinstance(s, int) and not isinstance(s, bool) for s in value):
            raise InputError(f"{what}: a list of seeds holds integers only, got {value!r}")
        text = ",".join(str(s) for s in value)
    elif isinstance(value, str):
        text = value
    else:
        raise InputError(f'{what}: give seeds as a string like "0-9" or "0,3,5", or a list of integers; got {value!r}')
    count = 0
    for part in text.split(","):
        a, dash, b = part.strip().partition("-")
        if dash and a.strip().isdigit() and b.strip().isdigit():
            count += max(int(b) - int(a) + 1, 0)
        else:
            count += 1
        if count > MAX_SEEDS:
            raise InputError(f"{what} {text!r}: at most {MAX_SEEDS:,} seeds")
    try:
        return parse_seeds(text)
    except ValueError as exc:
        raise InputError(f"{what}: {exc}") from None
