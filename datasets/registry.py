"""The registry of published datasets and their verified download (with pooch) into the user cache.

The registry shipped with the package (``data/registry.json``) can be extended with more registry files
named in ``$SGIM_REPRO_REGISTRY`` (paths separated by ``os.pathsep``). A file is ``{"datasets": [ENTRY,
...]}`` (a bare list or entry is refused); an entry: name, version, description, licence, sha256 and size
of the dataset ``.tar``, and URLs tried in order: ``package:FILE`` (shipped with the package),
``http(s)://...`` (downloaded by pooch: retried, verified before use, moved into place only when complete)
or a local path. Every file is checked as a whole by :func:`~sgim_repro.datasets.schema.check_registry`
before any entry is used (docs/reliability.md, "Datasets and registries").
"""

from __future__ import annotations

import os
import tempfile
from importlib import resources
from pathlib import Path

from sgim_repro.inputs import InputError, read_input
from sgim_repro.storage import user_cache_dir

from .folder import read_index, sha256_file, unpack, verify_folder
from .schema import INDEX, DatasetError, check_name, check_registry, check_version, confined, parse_json, show


def _package_file(name: str) -> Path:
    folder = Path(str(resources.files("sgim_repro.datasets") / "data"))
    return confined(folder / check_name(name, f"package file {show(name)}"), folder, "a package file")


def registry_files() -> list[Path]:
    """The registry files read, in order: the shipped one, then those named in ``$SGIM_REPRO_REGISTRY``."""
    extra = os.environ.get("SGIM_REPRO_REGISTRY", "")
    return [_package_file("registry.json"), *(Path(p) for p in extra.split(os.pathsep) if p)]


def registry() -> list[dict]:
    """Every registry entry (shipped first, then ``$SGIM_REPRO_REGISTRY`` files), checked and normalised.

    Raises:
        DatasetError: a file that is unreadable, not UTF-8, not JSON or not of the registry's shape (see
            :func:`~sgim_repro.datasets.schema.check_registry`), or two files giving one ``NAME@VERSION``
            different contents. The same entry twice is listed once.
    """
    out: list[dict] = []
    seen: dict[tuple[str, str], tuple[dict, Path]] = {}
    for f in registry_files():
        try:
            raw = read_input(f, "registry file")
        except InputError as exc:
            raise DatasetError(str(exc)) from None
        for e in check_registry(parse_json(raw, f"registry file {f}"), str(f)):
            key = (e["name"], e["version"])
            if key in seen:
                first, where = seen[key]
                if (first["sha256"], first["bytes"]) != (e["sha256"], e["bytes"]):
                    raise DatasetError(
                        f"registry file {f}: {key[0]}@{key[1]} is also in {where} with another sha256 or size: "
                        "remove one of them"
                    )
                continue
            seen[key] = (e, f)
            out.append(e)
    return out


def resolve(spec: str) -> dict:
    """The entry for ``NAME`` (its newest version) or ``NAME@VERSION``.

    Raises:
        DatasetError: a spec that is not a valid name (and version), or names no entry.
    """
    name, at, version = str(spec).partition("@")
    check_name(name, f"dataset {show(spec)}: the name")
    if at:
        version = check_version(version, f"dataset {show(spec)}: the version")
    entries = registry()
    found = [e for e in entries if e["name"] == name and (not at or e["version"] == version)]
    if not found:
        known = sorted({f"{e['name']}@{e['version']}" for e in entries})
        raise DatasetError(f"no dataset {spec!r} in the registry; known: {', '.join(known) or 'none'}")
    return max(found, key=lambda e: int(e["version"]))


#: The folder (inside the datasets cache) fetch downloads into: fetch's own, the only place it deletes files.
DOWNLOADS = ".downloads"


def datasets_dir() -> Path:
    """Where fetched datasets live (``$XDG_CACHE_HOME/sgim-repro/datasets``)."""
    return user_cache_dir() / "datasets"


def ensure_dir(folder: Path) -> Path:
    """``folder``, created if need be; a one-line :class:`DatasetError` if it cannot be."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise DatasetError(f"{folder}: cannot create the datasets cache: {exc}") from None
    return folder


def _download(url: str, entry: dict, into: Path, progress: bool) -> Path:
    import pooch

    fname = f"{entry['name']}-{entry['version']}.tar"
    p = pooch.create(
        path=into, base_url="", registry={fname: f"sha256:{entry['sha256']}"}, urls={fname: url}, retry_if_failed=3
    )
    return Path(p.fetch(fname, downloader=pooch.HTTPDownloader(progressbar=progress, timeout=60)))


def fetch(spec: str, *, progress: bool = False) -> Path:
    """Make dataset ``spec`` (``NAME[@VERSION]``) available in the cache; return its verified folder.

    The folder is ``NAME-VERSION`` inside the cache (both checked before any path is built, the result
    confined to the cache); a damaged copy there is replaced only once a good one is unpacked.

    Raises:
        DatasetError: unknown dataset, or no URL gave a file with the registered sha256 and size (nothing is
            left where a good file is expected).
    """
    entry = resolve(spec)
    root = ensure_dir(datasets_dir())
    stem = f"{entry['name']}-{entry['version']}"
    folder = root / stem
    confined(folder, root, f"dataset {stem}")
    if (folder / INDEX).is_file():
        try:
            verify_folder(folder)
            return folder
        except DatasetError:
            pass  # damaged in the cache: fetch again; unpack replaces it once the new copy is verified
    _clean_downloads(root / DOWNLOADS, f"{stem}.tar", entry["sha256"], temporaries_only=True)  # a killed fetch's
    errors = []
    for url in entry["urls"]:
        try:
            if url.startswith("package:"):
                tar = _package_file(url.removeprefix("package:"))
            elif url.startswith(("http://", "https://")):
                tar = _download(url, entry, ensure_dir(root / DOWNLOADS), progress)
            else:
                tar = Path(url.removeprefix("file://"))
            if not tar.is_file():
                raise DatasetError(f"{tar} does not exist")
            size = tar.stat().st_size
            if size != entry["bytes"]:
                raise DatasetError(f"{url}: {size} bytes, the registry says {entry['bytes']}")
            got = sha256_file(tar)
            if got != entry["sha256"]:
                raise DatasetError(f"{url}: sha256 {got} differs from the registry's {entry['sha256']}")
            return unpack(tar, folder)
        except (DatasetError, ValueError, OSError) as exc:
            errors.append(f"{url}: {exc}")
        except Exception as exc:  # noqa: BLE001 - a network library may raise anything; try the next URL
            errors.append(f"{url}: {type(exc).__name__}: {exc}")
    _clean_downloads(root / DOWNLOADS, f"{stem}.tar", entry["sha256"])
    raise DatasetError(f"could not fetch {entry['name']}@{entry['version']}: " + "; ".join(errors))


def _clean_downloads(folder: Path, fname: str, sha256: str, *, temporaries_only: bool = False) -> None:
    """Remove what fetch itself left in its own downloads folder: ``fname`` if its hash is not the registry's,
    and pooch's temporaries (``tmp*``, a download killed midway; ``temporaries_only``: those alone, as every
    fetch does first). Nothing outside that folder, no link, nothing else: a file of the user's is never
    deleted, whatever its name."""
    if not folder.is_dir() or folder.is_symlink():
        return
    for f in folder.iterdir():
        try:
            if f.is_symlink() or not f.is_file():
                continue
            if f.name.startswith("tmp") or (not temporaries_only and f.name == fname and sha256_file(f) != sha256):
                f.unlink()
        except OSError:
            pass  # best effort: what cannot be read or removed is left to the next fetch


def entry_for_tar(tar: Path, *, name: str, version: str, urls: list[str], description: str = "") -> dict:
    """A registry entry for a built dataset ``.tar`` (to publish it: add it to a registry file).

    Raises:
        DatasetError: a bad name or version, or a ``.tar`` that is not a good dataset.
    """
    tar = Path(tar)
    with tempfile.TemporaryDirectory() as tmp:
        index = read_index(unpack(tar, Path(tmp) / "x"))
    try:
        sha, size = sha256_file(tar), tar.stat().st_size
    except OSError as exc:
        raise DatasetError(f"{tar} is unreadable: {exc}") from None
    entry = {
        "name": name,
        "version": version,
        "description": description or index.get("description", ""),
        **({"licence": index["licence"]} if index.get("licence") else {}),  # only the one the dataset has
        "sha256": sha,
        "bytes": size,
        "urls": urls,
    }
    return check_registry({"datasets": [entry]}, f"(the entry for {tar})")[0]
