"""Event sinks: where the core's events go. The core only knows the :class:`Sink` protocol."""

from __future__ import annotations

from typing import Protocol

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
