"""Rebuilding an environment in another process (the environment checker's fresh-process digest, the viewer's
trace worker): a picklable recipe here, :func:`rebuild_env` there."""

from __future__ import annotations

import os
import sys
from collections.abc import Mapping
from typing import Any

from .factory import build_env


def rebuild_recipe(spec: str, options: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """What another process needs to build the same environment (:func:`rebuild_env` there): ``spec``,
    ``options``, and this process's ``sys.path`` and working folder (so that a module found through them,
    such as ``./toy_env.py``, is found there too). Picklable; every key is a builtin type."""
    return {"spec": spec, "options": dict(options or {}), "path": list(sys.path), "cwd": os.getcwd()}


def rebuild_env(recipe: Mapping[str, Any]) -> Any:
    """The other process's side of :func:`rebuild_recipe`: take the parent's ``sys.path`` and working folder
    (this process is the environment's from now on), then :func:`build_env`.

    Raises:
        EnvError, ConfigError: as :func:`build_env`; OSError: the working folder is gone.
    """
    sys.path[:] = list(recipe["path"])
    if os.getcwd() != recipe["cwd"]:
        os.chdir(recipe["cwd"])
    return build_env(recipe["spec"], recipe["options"])
