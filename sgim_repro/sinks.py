"""Event sinks: where the core's events go. The core only knows the :class:`Sink` protocol."""

from __future__ import annotations

from typing import Protocol

from .events import Event


class Sink(Protocol):
    """Receives events in order.

    A sink may also have ``annotate(name, fields)`` (a dict of text values): provenance that is not an
    event, e.g. an import-path environment's ``environment`` record, given before ``run_started``. The MCAP
    archive writes it as a metadata record; the core calls it only when the sink has it.
    """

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
        self.annotations: dict[str, dict[str, str]] = {}

    def emit(self, event: Event) -> None:
        """Append."""
        self.events.append(event)

    def annotate(self, name: str, fields: dict[str, str]) -> None:
        """Keep provenance records in ``annotations``."""
        self.annotations[name] = dict(fields)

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

    def annotate(self, name: str, fields: dict[str, str]) -> None:
        """Pass provenance on to every sink that takes it."""
        for s in self.sinks:
            if hasattr(s, "annotate"):
                s.annotate(name, fields)

    def close(self) -> None:
        """Close every sink."""
        for s in self.sinks:
            s.close()
