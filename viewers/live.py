"""The Rerun view of runs while they run (``sgim-repro run --viewer save|spawn|serve``), with the options of
``sgim-repro view``: one :class:`LiveView` per command, checked and (``serve``) its server started before any
run, then one sink per run (:meth:`LiveView.sink`), then :meth:`LiveView.finish`.
"""

from __future__ import annotations

from pathlib import Path

from .animation import parse_episodes
from .blueprint import ANIMATION, TIMELINE
from .rerun_sink import TRACES, RerunSink, recording
from .serve import DEFAULT_GRPC_PORT, DEFAULT_WEB_PORT, LOOPBACK

#: what ``mode`` may be
MODES = ("save", "spawn", "serve")


class LiveView:
    """The viewer side of ``run --viewer MODE``.

    Args:
        mode: ``save`` (an .rrd per run), ``spawn`` (a native viewer) or ``serve`` (the web viewer, served by a
            child process until :meth:`finish`; see :mod:`.serve`).
        port, web_port, bind: ``serve``: the gRPC port, the web viewer's port (0: any free one) and the address
            to listen on (loopback unless told), as ``view --serve`` takes them.
        trace, animate, timeline: as ``view`` takes them (see :class:`~.rerun_sink.RerunSink`).

    Raises:
        ValueError: a bad mode, trace, timeline or ``animate`` (its message names the option).
        ServeError: ``serve``: a port in use, equal ports, or a server that does not start (one line).
    """

    def __init__(
        self,
        mode: str,
        *,
        port: int = DEFAULT_GRPC_PORT,
        web_port: int = DEFAULT_WEB_PORT,
        bind: str = LOOPBACK,
        trace: str = "sampled",
        animate: str = "auto",
        timeline: str = TIMELINE,
    ) -> None:
        if mode not in MODES:
            raise ValueError(f"--viewer must be one of none, {', '.join(MODES)}, got {mode!r}")
        if trace not in TRACES:
            raise ValueError(f"--trace must be one of {', '.join(TRACES)}, got {trace!r}")
        if timeline not in (TIMELINE, ANIMATION):
            raise ValueError(f"--timeline must be {TIMELINE} or {ANIMATION}, got {timeline!r}")
        try:
            parse_episodes(animate)
        except ValueError as exc:
            raise ValueError(f"--animate: {exc}") from None
        self.mode, self.trace, self.animate, self.timeline = mode, trace, animate, timeline
        self.server = None
        if mode == "serve":
            from .serve import start_server

            self.server = start_server(bind, port, web_port)

    def sink(self, recording_id: str, world, path: Path | None = None) -> RerunSink:
        """The sink of one run (``save``: to ``path``, an .rrd); it does not wait for the trace worker."""
        rec = recording(
            recording_id,
            self.mode,
            path,
            server=self.server,
            timeline=self.timeline,
            animate=parse_episodes(self.animate) != "none",
        )
        return RerunSink(rec, world, trace=self.trace, animate=self.animate)

    def finish(self, say) -> None:
        """``serve``: print where to look and keep serving until Ctrl-C or SIGTERM, then stop the server."""
        if self.server is not None:
            from .serve import serve_until_interrupted

            server, self.server = self.server, None
            serve_until_interrupted(say, server)

    def stop(self) -> None:
        """Stop the server now, if any (on an error, or an interrupted command)."""
        if self.server is not None:
            server, self.server = self.server, None
            server.stop()
