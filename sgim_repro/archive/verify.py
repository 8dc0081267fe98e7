"""Re-run an archived run from its own config and seed, and compare: event by event and by sha256.

Everything that can fail on a damaged input is checked before the re-run starts (the archive, its start
event and config, the manifest beside it); the re-run is bounded by the config's budget (at most
:data:`~sgim_repro.config.MAX_MOVEMENTS`), compares as it goes (memory for the archived events only),
reports its progress, and for an incomplete archive stops once it is past the archived events.
"""

from __future__ import annotations

import hashlib
import json
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import msgspec

from ..config import ConfigError, from_nested, to_dict
from ..events import READABLE_SCHEMA_VERSIONS, SCHEMA_VERSION, Event, RunStarted
from ..fingerprint import platform_fingerprint
from ..sinks import Tee
from ..teach.person import NoRecordedAnswer, TeachError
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
    try:
        return from_nested(RunConfig, st.config, str(arc.path)), st.seed
    except (ConfigError, TypeError) as exc:
        raise ArchiveError(
            f"{arc.path}: the config of its run_started event is not a valid run config: {exc}"
        ) from None


def read_manifest(path: Path) -> dict | None:
    """The ``manifest.json`` beside an archive (None if there is none).

    Raises:
        ArchiveError: it is unreadable, not JSON, or not shaped like a manifest (naming the file).
    """
    manifest = path.parent / "manifest.json"
    if not manifest.exists():
        return None
    try:
        m = json.loads(manifest.read_bytes().decode("utf-8"))
    except IsADirectoryError:
        raise ArchiveError(f"{manifest} is a folder, not a run manifest") from None
    except OSError as exc:
        raise ArchiveError(f"{manifest}: cannot read the run manifest ({exc.strerror or exc})") from None
    except UnicodeDecodeError as exc:
        raise ArchiveError(f"{manifest} is damaged: not UTF-8 text (byte {exc.start})") from None
    except (ValueError, RecursionError) as exc:
        raise ArchiveError(f"{manifest} is damaged: not valid JSON ({exc})") from None
    if not isinstance(m, dict):
        raise ArchiveError(f"{manifest} is damaged: expected a JSON object, got {type(m).__name__}")
    for key in ("platform", "git"):
        if m.get(key) is not None and not isinstance(m[key], dict):
            raise ArchiveError(f"{manifest} is damaged: {key!r} is not an object")
    return m


class _PrefixDone(Exception):
    """The re-run of an incomplete archive went past the archived events, all equal."""


class _Compare:
    """A sink comparing the re-run's events with the archived ones as they come (keeps none of them).

    ``prefix``: the archive is incomplete; stop the re-run (:class:`_PrefixDone`) once it is past its end.
    """

    def __init__(
        self, old: list[Event], prefix: bool, added: dict | None = None, schema_version: int = SCHEMA_VERSION
    ) -> None:
        self.old, self.n, self.first, self.prefix = old, 0, None, prefix
        self.schema_version = schema_version  # the archive's: the re-run's start event is written in it
        self.added = added or {}  # config fields the archive predates, at their defaults
        self.start_config_only = False  # the start events differ in those fields (and the hash) alone

    def emit(self, event: Event) -> None:
        if isinstance(event, RunStarted) and event.schema_version != self.schema_version:
            event = msgspec.structs.replace(event, schema_version=self.schema_version)
        i, self.n = self.n, self.n + 1
        if self.first is None:
            if i >= len(self.old) and self.prefix:
                raise _PrefixDone
            if i >= len(self.old):
                self.first = {"index": i, "topic": "(end)", "archived": f"{len(self.old)} events", "rerun": "more"}
            elif self.old[i] != event:
                a = self.old[i]
                if self.added and isinstance(a, RunStarted) and _same_but_added(a, event, self.added):
                    self.start_config_only = True
                    return
                self.first = {"index": i, "topic": a.TOPIC, "archived": a.to_dict(), "rerun": event.to_dict()}

    def close(self) -> None:
        if self.first is not None and self.first["rerun"] == "more":
            self.first["rerun"] = f"{self.n} events"
        elif self.first is None and self.n != len(self.old):
            self.first = {
                "index": self.n,
                "topic": "(end)",
                "archived": f"{len(self.old)} events",
                "rerun": f"{self.n} events",
            }


def added_fields(archived: dict, current: dict, prefix: str = "") -> dict:
    """Fields of ``current`` (a config as a dict) that ``archived`` lacks, dotted, with their values: what a
    newer sgim-repro added to the config since the archive was made."""
    out = {}
    for k, v in current.items():
        if k not in archived:
            out[prefix + k] = v
        elif isinstance(v, dict) and isinstance(archived[k], dict):
            out |= added_fields(archived[k], v, f"{prefix}{k}.")
    return out


def _drop(d: dict, dotted: str) -> None:
    head, _, rest = dotted.partition(".")
    if rest:
        _drop(d.get(head, {}), rest)
    else:
        d.pop(head, None)


def _same_but_added(archived: RunStarted, rerun: Event, added: dict) -> bool:
    """The two start events differ only in the added config fields and so in the config hash."""
    new = rerun.to_dict()
    for name in added:
        _drop(new["config"], name)
    old = archived.to_dict()
    old["config_hash"] = new["config_hash"]
    return old == new


def environment_changes(archived: dict | None, cfg, world) -> list[str]:
    """How an import-path environment rebuilt now differs from the one archived (module source, version, config)."""
    from ..env.factory import is_builtin
    from ..env.provenance import provenance

    if is_builtin(cfg.env):
        return []
    if archived is None:
        return [f"the archive has no environment record for {cfg.env} (written by an older sgim-repro)"]
    now = provenance(cfg.env, dict(cfg.env_options), world.env)
    names = {"module_sha256": "module source", "version": "version", "distribution": "distribution", "config": "config"}
    return [
        f"environment {cfg.env}: {label} archived {archived.get(k)!r}, now {now[k]!r}"
        for k, label in names.items()
        if archived.get(k) != now[k]
    ]


def verify(
    run: str | Path,
    progress: Callable[[int, int], None] | None = None,
    *,
    env: str | None = None,
    trust_env: bool = False,
) -> VerifyResult:
    """Re-run ``run`` (a run directory or archive) and compare with its archive.

    Args:
        run: a run directory or an archive.
        progress: called after each episode of the re-run with (movements done, budget).
        env, trust_env: an import-path world is re-run only when the user names it (``env``, which must be
            the archive's) or trusts the archive (:func:`~sgim_repro.archive.trust.world_of_record`).

    Raises:
        ArchiveError: the archive or its manifest is missing, damaged or not an sgim-repro record, or names an
            import-path world the user did not name (before any re-run).
    """
    from .. import __version__
    from ..experiment import run as run_experiment
    from .trust import UntrustedWorldError, world_of_record

    path = archive_path(run)
    arc = read_archive(path)
    cfg, seed = config_of(arc)
    old = arc.events()
    m = read_manifest(path)
    try:
        world = world_of_record(cfg, env=env, trust=trust_env, where=str(path))
    except UntrustedWorldError as exc:
        raise ArchiveError(str(exc)) from None
    except ConfigError as exc:
        raise ArchiveError(f"{path}: cannot rebuild the world this run used: {exc}") from None
    if cfg.person != "none":  # the person of a taught run: replayed from the record's answers (data, not code)
        from ..experiment import with_person
        from ..teach.person import PersonTeacher, RecordedPerson

        events = (arc.decoded(t) for t in ("teach_request", "teach_answer", "teach_preview"))
        person = RecordedPerson(*events, env=world.env)  # outcomes executed again: the physics is checked too
        world = with_person(world, cfg, PersonTeacher(person))
    added = added_fields(arc.started().config, to_dict(cfg))
    version = arc.started().schema_version
    if version not in READABLE_SCHEMA_VERSIONS:
        raise ArchiveError(
            f"{path}: written with record schema version {version!r}; this sgim-repro {__version__} writes versions "
            f"{', '.join(map(str, READABLE_SCHEMA_VERSIONS))} (a newer sgim-repro made it?)"
        )
    cmp = _Compare(old, prefix=not arc.complete, added=added, schema_version=version)
    with tempfile.TemporaryDirectory() as tmp:
        new_path = Path(tmp) / "events.mcap"
        sink = McapSink(new_path, schema_version=version)  # an old archive is re-written in its own version
        try:
            run_experiment(cfg, seed, Tee(sink, cmp), world=world, progress=progress)
        except _PrefixDone:
            sink.abandon()
            n = len(old)
            cmp.first = {"index": n, "topic": "(end)", "archived": f"{n} events", "rerun": f"the same {n}, then more"}
            new_sha = f"not computed (the re-run stopped after the archive's {n} events)"
        except (NoRecordedAnswer, TeachError) as exc:  # a taught run: the record's answers end, or differ
            sink.abandon()
            n = len(old)
            if cmp.first is None:
                cmp.first = {"index": cmp.n, "topic": "teach_answer", "archived": f"{n} events", "rerun": str(exc)}
                if cmp.prefix and isinstance(exc, NoRecordedAnswer) and cmp.n == n:
                    cmp.first = {
                        "index": n,
                        "topic": "(end)",
                        "archived": f"{n} events",
                        "rerun": f"the same {n}, ending with the request the record left pending",
                    }
            new_sha = f"not computed (the re-run stopped: {exc})"
        else:
            sink.close()
            cmp.close()
            new_sha = hashlib.sha256(new_path.read_bytes()).hexdigest()
    old_sha = hashlib.sha256(path.read_bytes()).hexdigest()
    first = cmp.first
    causes = []
    st = arc.started()
    if st.package_version != __version__:
        causes.append(f"code version: archived with sgim-repro {st.package_version}, re-run with {__version__}")
    if st.world_data_hash != world.data_hash:
        causes.append(f"world data (teachers, benchmark): archived {st.world_data_hash}, now {world.data_hash}")
    causes += environment_changes(arc.metadata.get("environment"), cfg, world)
    if m is not None:
        here, there = platform_fingerprint(), m.get("platform") or {}
        diff = [k for k in sorted(set(there) | set(here)) if there.get(k) != here.get(k)]
        if diff:
            causes.append("platform: " + ", ".join(f"{k} {there.get(k)!r} -> {here.get(k)!r}" for k in diff))
        git = m.get("git")
        if git and git.get("dirty"):
            causes.append(
                f"the archived run came from a modified checkout (commit {str(git.get('commit', '?'))[:12]}, dirty)"
            )
    if added:
        shown = ", ".join(f"{k}={v!r}" for k, v in sorted(added.items()))
        causes.append(
            f"the archive predates {len(added)} config field(s), re-run at their defaults ({shown}); "
            + (
                "its start event differs in them (and the config hash) alone"
                if cmp.start_config_only
                else "the start event differs beyond them"
            )
        )
    if not arc.complete:
        causes.append(arc.problem or "the archive is incomplete")
    identical = first is None and old_sha == new_sha and not cmp.start_config_only
    if first is None and old_sha != new_sha and not causes:
        causes.append("same events but different bytes: the MCAP library or its settings changed")
    return VerifyResult(identical, old_sha, new_sha, len(old), first, causes)
