"""The registry of published datasets and their verified download (with pooch) into the user cache.

The registry shipped with the package (``data/registry.json``) can be extended with more registry files
named in ``$SGIM_REPRO_REGISTRY`` (paths separated by ``os.pathsep``). An entry: name, version,
description, licence, sha256 and size of the dataset ``.tar``, and URLs tried in order: ``package:FILE``
(shipped with the package), ``http(s)://...`` (downloaded by pooch: retried, verified before use, moved
into place only when complete) or a local path.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import tempfile
from importlib import resources
from pathlib import Path

from .format import INDEX, DatasetError, unpack, verify_folder


def _package_file(name: str) -> Path:
    return Path(str(resources.files("sgim_repro.datasets") / "data" / name))


def registry() -> list[dict]:
    """Every registry entry (shipped first, then ``$SGIM_REPRO_REGISTRY`` files)."""
    files = [_package_file("registry.json")]
    extra = os.environ.get("SGIM_REPRO_REGISTRY", "")
    files += [Path(p) for p in extra.split(os.pathsep) if p]
    out = []
    for f in files:
        try:
            data = json.loads(f.read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise DatasetError(f"registry file {f} is unreadable: {exc}") from None
        for e in data.get("datasets", []):
            missing = [k for k in ("name", "version", "sha256", "bytes", "urls") if k not in e]
            if missing:
                raise DatasetError(f"registry file {f}: entry {e.get('name', '?')} lacks {', '.join(missing)}")
            out.append(e)
    return out


def _version_key(v: str) -> tuple:
    return tuple(int(x) if x.isdigit() else x for x in str(v).replace("-", ".").split("."))


def resolve(spec: str) -> dict:
    """The entry for ``NAME`` (its newest version) or ``NAME@VERSION``."""
    name, _, version = spec.partition("@")
    entries = [e for e in registry() if e["name"] == name and (not version or str(e["version"]) == version)]
    if not entries:
        known = sorted({f"{e['name']}@{e['version']}" for e in registry()})
        raise DatasetError(f"no dataset {spec!r} in the registry; known: {', '.join(known) or 'none'}")
    return max(entries, key=lambda e: _version_key(e["version"]))


def datasets_dir() -> Path:
    """Where fetched datasets live (``$XDG_CACHE_HOME/sgim-repro/datasets``)."""
    from sgim_repro.env.world import user_cache_dir

    return user_cache_dir() / "datasets"


def _sha256_file(p: Path) -> str:
    h = hashlib.sha256()
    with open(p, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _download(url: str, entry: dict, into: Path, progress: bool) -> Path:
    import pooch

    fname = f"{entry['name']}-{entry['version']}.tar"
    p = pooch.create(
        path=into, base_url="", registry={fname: f"sha256:{entry['sha256']}"}, urls={fname: url}, retry_if_failed=3
    )
    return Path(p.fetch(fname, downloader=pooch.HTTPDownloader(progressbar=progress, timeout=60)))


def fetch(spec: str, *, progress: bool = False) -> Path:
    """Make dataset ``spec`` (``NAME[@VERSION]``) available in the cache; return its verified folder.

    Raises:
        DatasetError: unknown dataset, or no URL gave a file with the registered sha256 (nothing is left
            where a good file is expected).
    """
    entry = resolve(spec)
    root = datasets_dir()
    root.mkdir(parents=True, exist_ok=True)
    folder = root / f"{entry['name']}-{entry['version']}"
    if (folder / INDEX).is_file():
        try:
            verify_folder(folder)
            return folder
        except DatasetError:
            shutil.rmtree(folder)  # damaged in the cache: fetch again
    errors = []
    for url in entry["urls"]:
        try:
            if url.startswith("package:"):
                tar = _package_file(url.removeprefix("package:"))
            elif url.startswith(("http://", "https://")):
                tar = _download(url, entry, root, progress)
            else:
                tar = Path(url.removeprefix("file://"))
            if not tar.is_file():
                raise DatasetError(f"{tar} does not exist")
            got = _sha256_file(tar)
            if got != entry["sha256"]:
                raise DatasetError(f"{url}: sha256 {got} differs from the registry's {entry['sha256']}")
            return unpack(tar, folder)
        except (DatasetError, ValueError, OSError) as exc:
            errors.append(f"{url}: {exc}")
        except Exception as exc:  # noqa: BLE001 - a network library may raise anything; try the next URL
            errors.append(f"{url}: {type(exc).__name__}: {exc}")
    for leftover in root.glob(f"{entry['name']}-{entry['version']}.tar*"):
        if leftover.is_file() and _sha256_file(leftover) != entry["sha256"]:
            leftover.unlink()
    raise DatasetError(f"could not fetch {entry['name']}@{entry['version']}: " + "; ".join(errors))


def entry_for_tar(tar: Path, *, name: str, version: str, urls: list[str], description: str = "") -> dict:
    """A registry entry for a built dataset ``.tar`` (to publish it: add it to a registry file)."""
    with tempfile.TemporaryDirectory() as tmp:
        index = json.loads(unpack(tar, Path(tmp) / "x").joinpath(INDEX).read_text())
    return {
        "name": name,
        "version": version,
        "description": description or index.get("description", ""),
        "licence": index.get("licence", ""),
        "sha256": _sha256_file(tar),
        "bytes": tar.stat().st_size,
        "urls": urls,
    }
