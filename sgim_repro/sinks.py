"""Event sinks: where the core's events go. The core only knows the :class:`Sink` protocol."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Protocol

from .config import canonical_json
from .events import Event


class Sink(Protocol):
    """Receives events in order."""

    def emit(self, event: Event) -> None:
        """Take one event."""
        ...

    def close(self) -> None:
        """Flush and release resources."""
        ...


class MemorySink:
    """Keeps events in a list (tests, small runs)."""

    def __init__(self) -> None:
        self.events: list[Event] = []

    def emit(self, event: Event) -> None:
        """Append."""
        self.events.append(event)

    def close(self) -> None:
        """Nothing to release."""

    def of(self, cls: type[Event]) -> list:
        """The events of one type, in order."""
        return [e for e in self.events if isinstance(e, cls)]


class JsonlSink:
    """One canonical JSON object per line, ``{"topic": ..., ...fields}``; flushed every ``flush_every`` events."""

    def __init__(self, path: Path, flush_every: int = 1000) -> None:
        self.path = path
        self._f = open(path, "x", encoding="utf-8")  # noqa: SIM115 - closed in close()
        self._n = 0
        self.flush_every = flush_every

    def emit(self, event: Event) -> None:
        """Write one line."""
        self._f.write(canonical_json({"topic": event.TOPIC, **event.to_dict()}) + "\n")
        self._n += 1
        if self._n % self.flush_every == 0:
            self._f.flush()

    def close(self) -> None:
        """Flush, fsync and close."""
        if not self._f.closed:
            self._f.flush()
            os.fsync(self._f.fileno())
            self._f.close()


class Tee:
    """Fans events out to several sinks."""

    def __init__(self, *sinks: Sink) -> None:
        self.sinks = sinks

    def emit(self, event: Event) -> None:
        """Emit to every sink."""
        for s in self.sinks:
            s.emit(event)

    def close(self) -> None:
        """Close every sink."""
        for s in self.sinks:
            s.close()
