"""Re-run an archived run from its own config and seed, and compare: event by event and by sha256."""

from __future__ import annotations

import hashlib
import json
import tempfile
from dataclasses import dataclass
from pathlib import Path

from ..config import from_nested
from ..fingerprint import platform_fingerprint
from ..sinks import MemorySink, Tee
from .reader import Archive, ArchiveError, read_archive
from .writer import McapSink


@dataclass(frozen=True)
class VerifyResult:
    """Outcome of a verification.

    Attributes:
        identical: same events and same bytes.
        archived_sha256, rerun_sha256: of the two archives.
        first_difference: index, topic and the two versions of the first differing event (None if none).
        causes: likely causes, in words (code version, world data, platform).
    """

    identical: bool
    archived_sha256: str
    rerun_sha256: str
    n_events: int
    first_difference: dict | None
    causes: list[str]


def archive_path(run: str | Path) -> Path:
    """The archive of a run directory (or the archive file itself)."""
    p = Path(run)
    return p / "events.mcap" if p.is_dir() else p


def config_of(arc: Archive):
    """The :class:`RunConfig` and seed an archive was made with."""
    from ..experiment import RunConfig

    st = arc.started()
    if st is None:
        raise ArchiveError(f"{arc.path} has no run_started event: nothing to re-run")
    return from_nested(RunConfig, st.config, str(arc.path)), st.seed


def verify(run: str | Path) -> VerifyResult:
    """Re-run ``run`` (a run directory or archive) and compare with its archive."""
    from .. import __version__
    from ..experiment import load_world
    from ..experiment import run as run_experiment

    path = archive_path(run)
    arc = read_archive(path)
    cfg, seed = config_of(arc)
    old = arc.events()
    world = load_world(cfg)
    mem = MemorySink()
    with tempfile.TemporaryDirectory() as tmp:
        new_path = Path(tmp) / "events.mcap"
        sink = McapSink(new_path)
        run_experiment(cfg, seed, Tee(sink, mem), world=world)
        sink.close()
        new_sha = hashlib.sha256(new_path.read_bytes()).hexdigest()
    old_sha = hashlib.sha256(path.read_bytes()).hexdigest()
    first = None
    for i, (a, b) in enumerate(zip(old, mem.events, strict=False)):
        if a != b:
            first = {"index": i, "topic": a.TOPIC, "archived": a.to_dict(), "rerun": b.to_dict()}
            break
    if first is None and len(old) != len(mem.events):
        i = min(len(old), len(mem.events))
        first = {"index": i, "topic": "(end)", "archived": f"{len(old)} events", "rerun": f"{len(mem.events)} events"}
    causes = []
    st = arc.started()
    if st.package_version != __version__:
        causes.append(f"code version: archived with sgim-repro {st.package_version}, re-run with {__version__}")
    if st.world_data_hash != world.data_hash:
        causes.append(f"world data (teachers, benchmark): archived {st.world_data_hash}, now {world.data_hash}")
    manifest = path.parent / "manifest.json"
    if manifest.is_file():
        m = json.loads(manifest.read_text())
        here = platform_fingerprint()
        diff = [
            k for k in sorted(set(m.get("platform", {})) | set(here)) if m.get("platform", {}).get(k) != here.get(k)
        ]
        if diff:
            causes.append("platform: " + ", ".join(f"{k} {m['platform'].get(k)!r} -> {here.get(k)!r}" for k in diff))
        git = m.get("git")
        if git and git.get("dirty"):
            causes.append(
                f"the archived run came from a modified checkout (commit {git.get('commit', '?')[:12]}, dirty)"
            )
    if not arc.complete:
        causes.append(arc.problem or "the archive is incomplete")
    identical = first is None and old_sha == new_sha
    if first is None and old_sha != new_sha and not causes:
        causes.append("same events but different bytes: the MCAP library or its settings changed")
    return VerifyResult(identical, old_sha, new_sha, len(old), first, causes)
