"""A platform fingerprint recorded with every run, so that a mismatch can name its cause."""

from __future__ import annotations

import platform
import sys
from functools import cache
from importlib import metadata


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.lower().startswith(("model name", "cpu model", "hardware")):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def _version(dist: str) -> str:
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return "not installed"


@cache
def platform_fingerprint() -> dict[str, str]:
    """CPU, OS, Python and the versions of the libraries on the numeric path (a JSON-able dict)."""
    import pymunk

    libc = " ".join(platform.libc_ver()).strip() or "unknown"
    return {
        "cpu": _cpu_model(),
        "machine": platform.machine(),
        "os": f"{platform.system()} {platform.release()}",
        "libc": libc,
        "python": sys.version.split()[0],
        "numpy": _version("numpy"),
        "scipy": _version("scipy"),
        "pymunk": _version("pymunk"),
        "chipmunk": pymunk.chipmunk_version,
        "sgim_repro": _version("sgim-repro"),
    }
