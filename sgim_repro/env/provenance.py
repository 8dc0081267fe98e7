"""What names a factory-built environment in its archive: the ``environment`` metadata (:func:`provenance`)."""

from __future__ import annotations

import functools
import hashlib
import importlib.metadata
import sys
from collections.abc import Mapping
from typing import Any

from ..config import canonical_json, to_dict


def env_config(env: Any) -> dict | None:
    """An environment's self-description (its ``config``) as a JSON-able dict, or None."""
    cfg = getattr(env, "config", None)
    if cfg is None:
        return None
    if hasattr(cfg, "__dataclass_fields__"):
        return to_dict(cfg)
    if isinstance(cfg, Mapping):
        return {str(k): v for k, v in cfg.items()}
    return {"repr": repr(cfg)}


@functools.cache
def _packages_distributions() -> Mapping[str, list[str]]:
    """:func:`importlib.metadata.packages_distributions`, once per process (it reads every installed
    distribution's file list: 0.1 to 0.7 s)."""
    return importlib.metadata.packages_distributions()


def provenance(spec: str, options: Mapping[str, Any], env: Any) -> dict[str, str]:
    """What names a factory-built environment (archived as MCAP metadata ``environment``; all values text).

    Keys: ``factory`` (the import path), ``options`` (JSON), ``module_sha256`` (of the module's source
    file, or ``unknown``), ``distribution`` and ``version`` (of the installed distribution that provides
    the module, else the module's ``__version__``, else ``none``), ``config`` (JSON of :func:`env_config`).
    """
    module = sys.modules.get(spec.partition(":")[0])
    src = getattr(module, "__file__", None)
    try:
        with open(src, "rb") as f:  # type: ignore[arg-type]
            sha = hashlib.sha256(f.read()).hexdigest()
    except (OSError, TypeError):
        sha = "unknown"
    top = spec.partition(":")[0].split(".")[0]
    dists = _packages_distributions().get(top, [])
    if dists:
        dist, version = dists[0], importlib.metadata.version(dists[0])
    else:
        dist, version = "none", str(getattr(module, "__version__", "none"))
    return {
        "factory": spec,
        "options": canonical_json(dict(options)),
        "module_sha256": sha,
        "distribution": dist,
        "version": version,
        "config": canonical_json(env_config(env)),
    }
