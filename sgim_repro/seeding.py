"""Named random generators spawned from a root seed.

Two roots (spec §4): the *world seed* fixes data shared by all runs (oracle, teachers' sets, benchmark);
the *run seed* drives everything in one run. Each stream is a :class:`numpy.random.Generator` derived
from ``SeedSequence(seed, spawn_key=(crc32(name),))``: independent of the order in which streams are
asked for, and stable across processes and machines.
"""

from __future__ import annotations

import zlib

import numpy as np


def generator(seed: int, name: str) -> np.random.Generator:
    """The generator called ``name`` under root ``seed`` (a non-negative integer)."""
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        raise ValueError(f"a seed must be a non-negative integer, got {seed!r}")
    ss = np.random.SeedSequence(seed, spawn_key=(zlib.crc32(name.encode("utf-8")),))
    return np.random.Generator(np.random.PCG64(ss))
