"""The report every environment check writes: one :class:`CheckLine` per check, in a :class:`CheckReport` per
section (``contract``: :mod:`.contract_check`, any environment; ``tabletop``: :mod:`.tabletop_check`)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

OK, WARN, FAIL = "ok", "warn", "FAIL"


@dataclass(frozen=True)
class CheckLine:
    """One check's verdict.

    Attributes:
        section: ``"contract"`` (any environment) or ``"tabletop"`` (the arm's own properties).
        name: the check, e.g. ``"policy_refusal"``.
        status: ``"ok"``, ``"warn"`` (worth knowing, not a failure) or ``"FAIL"``.
        detail: what was measured (ok), or why it warns or fails.
    """

    section: str
    name: str
    status: str
    detail: str


@dataclass
class CheckReport:
    """Measured properties (``values``), the failures (check name -> reason), the warnings, and one
    :class:`CheckLine` per check in the order they ran."""

    values: dict[str, Any] = field(default_factory=dict)
    failures: dict[str, str] = field(default_factory=dict)
    warnings: dict[str, str] = field(default_factory=dict)
    lines: list[CheckLine] = field(default_factory=list)
    section: str = "contract"

    @property
    def ok(self) -> bool:
        """True when every required property holds (warnings allowed)."""
        return not self.failures

    def require(self, name: str, holds: bool, reason: str, detail: str = "") -> None:
        """Record a pass/fail property: ``reason`` says why it fails, ``detail`` what was measured if it holds."""
        if holds:
            self.passed(name, detail)
        else:
            self.fail(name, reason)

    def passed(self, name: str, detail: str) -> None:
        """Record a check that holds (or a value that is only reported)."""
        self.lines.append(CheckLine(self.section, name, OK, detail))

    def warn(self, name: str, reason: str) -> None:
        """Record a warning (not a failure)."""
        self.warnings[name] = reason
        self.lines.append(CheckLine(self.section, name, WARN, reason))

    def fail(self, name: str, reason: str) -> None:
        """Record a failure."""
        self.failures[name] = reason
        self.lines.append(CheckLine(self.section, name, FAIL, reason))
