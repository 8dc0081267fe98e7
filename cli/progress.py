"""Progress on stderr, by stage: a bar on a terminal, one line per stage elsewhere, nothing with ``--quiet``.

A command's work is a few stages (``figure``: select the runs, read their tables, draw each figure; ``run``: each
run). On a terminal each stage is a transient bar (a spinner and the time for a stage that counts nothing),
erased when the stage ends, so what the command prints next never lands on a stale bar. When stderr is not a
terminal (a pipe, a log, CI) each stage is one line ``<command>: <stage>``, written when the stage starts; a
stage that counts work it learns the size of on its first count (fresh runs: how many are cached) writes its
line then.
"""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Callable, Iterator


class Stages:
    """The stages of one command's progress.

    Args:
        command: the prefix of a stage's line off a terminal (``figure``).
        quiet: report nothing.
        terminal: draw bars; default: whether stderr is a terminal (as Rich decides it).
    """

    def __init__(self, command: str, quiet: bool = False, terminal: bool | None = None) -> None:
        from rich.console import Console

        self.command = command
        self.quiet = quiet
        self.console = Console(stderr=True)
        self.terminal = self.console.is_terminal if terminal is None else terminal
        self._bar = None  # the Progress of the stage under way, on a terminal

    def line(self, text: str) -> None:
        """One line on stderr (not with quiet): e.g. a stage's, or a note between stages."""
        if self.quiet:
            return
        if self._bar is not None:  # above the bar of the stage under way
            self._bar.console.print(f"{self.command}: {text}", markup=False, highlight=False)
        else:
            print(f"{self.command}: {text}", file=sys.stderr, flush=True)

    @contextlib.contextmanager
    def stage(
        self, text: str, total: int | None = None, counted: Callable[[int, int], str] | None = None
    ) -> Iterator[Callable[[int, int | None], None]]:
        """A stage: yields ``update(done, total)``.

        Args:
            text: what the stage does (``reading the tables of 72 runs``).
            total: its size, when known at the start (a bar from the start).
            counted: off a terminal, the stage's line is written at its first ``update``, as
                ``counted(done, total)`` (or ``text`` if it never counts).
        """
        said = [False]

        def say(line: str) -> None:
            if not said[0]:
                said[0] = True
                self.line(line)

        if self.quiet:
            yield lambda done, n=None: None
            return
        if not self.terminal:
            if counted is None:
                say(text)

            def update(done: int, n: int | None = None) -> None:
                if counted is not None:
                    say(counted(done, n if n is not None else total or 0))

            try:
                yield update
            finally:
                say(text)
            return
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            SpinnerColumn,
            TextColumn,
            TimeElapsedColumn,
            TimeRemainingColumn,
        )

        counts = total is not None or counted is not None  # a bar and a count; else a spinner and the time
        columns = (BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(), TimeRemainingColumn()) if counts else ()
        bar = Progress(
            SpinnerColumn(),
            TextColumn("{task.description}"),
            *(columns or (TimeElapsedColumn(),)),
            console=self.console,
            transient=True,
            redirect_stdout=False,  # results go to stdout, never through the bar's console (stderr)
            redirect_stderr=False,
        )
        task = bar.add_task(text, total=total)
        with bar:
            self._bar = bar
            try:
                yield lambda done, n=None: bar.update(task, completed=done, total=n if n is not None else total)
            finally:
                self._bar = None
        # the bar is stopped and erased here: what follows is printed on a clean line
