"""The Rerun view of a run: a sink that turns events into a Rerun recording (STYLE principles 6-8).

Entity paths (defined here once):

* ``world/...``: the top-down scene in metres: subspace outlines, benchmark points and teachers'
  demonstrations (static), the goal of each episode, the demonstration received, the arm and ball path
  of re-executed movements (by default the first movement of each episode), reached outcomes coloured by
  strategy (refreshed at every evaluation).
* ``lanes/strategy``, ``lanes/teacher``, ``lanes/outcome_type``: ``StateChange`` lanes of the choices.
* ``regions/<type>``: the region tree as boxes in normalised outcome coordinates.
* ``error/<type>``, ``competence/<strategy>``, ``interest/<type>/region-<id>/<strategy>``: time series,
  sent with the columnar API when the run ends.
* ``log``: splits and the run's start and end.

One timeline, ``movement`` (a sequence: movements executed so far). The recording is a view: it can be
regenerated from the archive at any time (``sgim-repro view``), and is never the record.
"""

from __future__ import annotations

import math
from collections import defaultdict

import numpy as np
import rerun as rr

from sgim_repro.events import (
    Decision,
    Demonstration,
    EpisodeCompetence,
    Evaluation,
    Event,
    InterestUpdate,
    Movement,
    RegionSplit,
    RunFinished,
    RunStarted,
)

TIMELINE = "movement"
APP_ID = "sgim_repro"

PALETTE = [
    (31, 119, 180),
    (214, 39, 40),
    (44, 160, 44),
    (255, 127, 14),
    (148, 103, 189),
    (140, 86, 75),
    (227, 119, 194),
    (127, 127, 127),
    (188, 189, 34),
    (23, 190, 207),
]


def strategy_colour(names: tuple[str, ...], name: str) -> tuple[int, int, int]:
    """A fixed colour per strategy (by its position in the run's strategy list)."""
    return PALETTE[names.index(name) % len(PALETTE)] if name in names else (0, 0, 0)


def default_blueprint():
    """The layout shipped with the package: scene | error and interest | lanes and log."""
    import rerun.blueprint as rrb

    whole_run = rrb.VisibleTimeRange(
        TIMELINE, start=rrb.TimeRangeBoundary.infinite(), end=rrb.TimeRangeBoundary.infinite()
    )

    def series(origin: str, name: str):
        return rrb.TimeSeriesView(origin=origin, name=name, time_ranges=[whole_run])

    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.Spatial2DView(origin="/world", name="table (m)"),
                rrb.Spatial2DView(origin="/regions", name="regions (normalised outcome space; one box per subspace)"),
            ),
            rrb.Vertical(
                series("/error", "benchmark error"),
                series("/competence", "competence"),
                series("/interest", "interest"),
            ),
            rrb.Vertical(
                rrb.StateTimelineView(origin="/lanes", name="choices"), rrb.TextLogView(origin="/log", name="log")
            ),
            column_shares=[2, 2, 1],
        ),
        collapse_panels=True,
    )


class RerunSink:
    """Logs a run's events to a Rerun recording.

    Args:
        rec: an explicit recording stream (never the global one).
        world: the run's world (for drawing, and to re-execute movements for their paths).
        trace: which movements to re-execute and draw with the arm and ball path: ``"first"`` (the first
            of each episode), ``"all"`` or ``"none"``.
        trace_in_worker: re-execute in a separate process (the second core of a 2-core machine), so
            that drawing paths does not slow a live run; ``None``: when the machine has 2+ cores.

    Per-episode rows (choice lanes, goals, demonstrations) are buffered and sent with the columnar API
    at every evaluation and at the end, so a live viewer lags by at most one evaluation period.
    """

    def __init__(
        self, rec: rr.RecordingStream, world, *, trace: str = "first", trace_in_worker: bool | None = None
    ) -> None:
        if trace not in ("first", "all", "none"):
            raise ValueError(f"trace must be first, all or none, got {trace!r}")
        self.rec, self.world, self.trace = rec, world, trace
        import os

        if trace_in_worker is None:
            trace_in_worker = (os.cpu_count() or 1) > 1 and trace != "none"
        self._worker = None
        if trace_in_worker:
            from .trace_worker import TraceWorker

            self._worker = TraceWorker(world.env)
        self._colour_of: dict[int, tuple[int, int, int]] = {}
        self._traces: list[tuple] = []
        self._rows: dict[str, list] = defaultdict(list)
        self.env = world.env
        self.polar = getattr(self.env, "name", "") == "tabletop"
        self.strategies: tuple[str, ...] = ()
        self._episode_strategy = ""
        self._first_of_episode = False
        self._xy: list[tuple[float, float]] = []
        self._colours: list[tuple[int, int, int]] = []
        self._shown = 0
        self._series: dict[str, tuple[list[int], list[float]]] = defaultdict(lambda: ([], []))
        self._leaves: dict[int, tuple[str, tuple[float, ...], tuple[float, ...]]] = {}
        self._closed = False

    # ----- helpers -------------------------------------------------------------------------------
    def xy(self, value) -> tuple[float, float]:
        """A value of the outcome space as a point on the table (metres)."""
        if self.polar:
            a, d = value
            return d * math.cos(a), d * math.sin(a)
        return float(value[0]), float(value[1])

    def _time(self, movement: int) -> None:
        self.rec.set_time(TIMELINE, sequence=movement)

    def _point(self, t: int, path: str, v: float) -> None:
        ts, vs = self._series[path]
        ts.append(t)
        vs.append(v)

    # ----- static content ------------------------------------------------------------------------
    def _static(self, ev: RunStarted) -> None:
        rec = self.rec
        self.strategies = tuple(ev.strategies)
        for s in self.env.spaces:
            if self.polar:
                a0, r0 = s.low
                a1, r1 = s.high
                th = np.linspace(a0, a1, 64)
                outline = np.concatenate(
                    [np.c_[r1 * np.cos(th), r1 * np.sin(th)], np.c_[r0 * np.cos(th[::-1]), r0 * np.sin(th[::-1])]]
                )
                outline = np.vstack([outline, outline[:1]])
            else:
                (x0, y0), (x1, y1) = s.low, s.high
                outline = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1], [x0, y0]])
            rec.log(
                f"world/subspace/{s.name}",
                rr.LineStrips2D([outline], colors=[(150, 150, 150)], radii=0.005),
                static=True,
            )
            rec.log(
                f"regions/{s.name}",
                rr.Boxes2D(mins=[[1.2 * self._kind_index(s.name), 0]], sizes=[[1, 1]], labels=[f"{s.name} 0"]),
                static=False,
            )
        for kind, pts in self.world.benchmark.items():
            rec.log(
                f"world/benchmark/{kind}",
                rr.Points2D([self.xy(p) for p in pts], colors=[(0, 0, 0)], radii=0.02),
                static=True,
            )
        for n, t in enumerate(self.world.teachers, start=1):
            rec.log(
                f"world/teachers/{t.name}",
                rr.Points2D(
                    [self.xy(d.outcome) for d in t.demos], colors=[PALETTE[(n + 5) % len(PALETTE)]], radii=0.025
                ),
                static=True,
            )
        rec.log(
            "lanes/strategy",
            rr.StateConfiguration(
                values=list(self.strategies),
                labels=list(self.strategies),
                colors=[strategy_colour(self.strategies, s) for s in self.strategies],
            ),
            static=True,
        )
        rec.log(
            "log", rr.TextLog(f"{ev.algorithm} seed {ev.seed}: config {ev.config_hash}, world {ev.world_data_hash}")
        )
        for i, s in enumerate(self.env.spaces):
            self._leaves[i] = (s.name, (0.0,) * s.dim, (1.0,) * s.dim)

    # ----- the sink protocol ----------------------------------------------------------------------
    def emit(self, event: Event) -> None:
        """Log one event."""
        rec = self.rec
        if isinstance(event, RunStarted):
            self._time(0)
            self._static(event)
        elif isinstance(event, Decision):
            self._episode_strategy = event.strategy
            self._first_of_episode = True
            t = event.movement
            self._rows["lanes/strategy"].append((t, event.strategy))
            self._rows["lanes/teacher"].append((t, f"teacher-{event.teacher}" if event.teacher else "none"))
            self._rows["lanes/outcome_type"].append((t, event.kind))
            colour = strategy_colour(self.strategies, event.strategy)
            self._rows["world/goal"].append((t, self.xy(event.goal), colour))
        elif isinstance(event, Demonstration):
            colour = PALETTE[(event.teacher + 5) % len(PALETTE)]
            self._rows["world/demonstration"].append((event.movement, self.xy(event.outcome), colour))
        elif isinstance(event, Movement):
            self._xy.append(self.xy(event.value))
            self._colours.append(strategy_colour(self.strategies, self._episode_strategy))
            if self.trace == "all" or (self.trace == "first" and self._first_of_episode):
                self._draw_movement(event)
            self._first_of_episode = False
        elif isinstance(event, EpisodeCompetence):
            self._point(event.movement, f"competence/{event.strategy}", event.competence)
        elif isinstance(event, InterestUpdate):
            kind = self._leaves.get(event.region, ("?",))[0]
            self._point(len(self._xy), f"interest/{kind}/region-{event.region}/{event.strategy}", event.interest)
        elif isinstance(event, RegionSplit):
            self._time(len(self._xy))
            self._leaves.pop(event.parent, None)
            self._leaves[event.left] = (event.kind, event.left_low, event.left_high)
            self._leaves[event.right] = (event.kind, event.right_low, event.right_high)
            self._log_regions(event.kind)
            rec.log(
                "log", rr.TextLog(f"split region {event.parent} ({event.kind}) at dim {event.dim} = {event.value:.3f}")
            )
        elif isinstance(event, Evaluation):
            for kind, err in event.errors.items():
                self._point(event.movement, f"error/{kind}", err)
            self._point(event.movement, "error/mean", event.mean_error)
            self._drain()
            self._flush_rows()
            if len(self._xy) > self._shown:
                # only the outcomes new since the last evaluation: one entity per batch keeps the earlier ones visible
                self._time(event.movement)
                batch = slice(self._shown, len(self._xy))
                rec.log(
                    f"world/outcomes/m{self._shown:07d}",
                    rr.Points2D(self._xy[batch], colors=self._colours[batch], radii=0.012),
                )
                self._shown = len(self._xy)
        elif isinstance(event, RunFinished):
            self._time(event.movements)
            rec.log(
                "log", rr.TextLog(f"finished: {event.movements} movements, final error {event.final_mean_error:.4f}")
            )

    def _draw_movement(self, ev: Movement) -> None:
        colour = strategy_colour(self.strategies, self._episode_strategy)
        if self._worker is not None:
            self._colour_of[ev.index] = colour
            try:
                self._worker.submit(ev.index, ev.policy)
                self._drain()
                return
            except OSError as exc:  # the child died: draw in this process from now on
                self.rec.log("log", rr.TextLog(f"trace worker stopped ({exc}); tracing in process"))
                self._worker = None
                self._colour_of.pop(ev.index, None)
        from .trace_worker import trace_of

        tr = trace_of(self.env, ev.policy, ev.index)
        if tr is not None:
            self._log_trace(ev.index, colour, *tr)

    def _log_trace(self, index: int, colour, joints, ball) -> None:
        self._traces.append((index, colour, joints, ball))

    def _drain(self) -> None:
        """Log the traces the worker has sent back so far."""
        import queue

        while self._worker is not None:
            try:
                index, joints, ball = self._worker.results.get_nowait()
            except queue.Empty:
                return
            colour = self._colour_of.pop(index)
            if joints is not None:
                self._log_trace(index, colour, joints, ball)

    def _flush_rows(self) -> None:
        """Send the buffered per-episode rows with the columnar API."""
        for path, rows in sorted(self._rows.items()):
            if not rows:
                continue
            times = rr.TimeColumn(TIMELINE, sequence=np.asarray([r[0] for r in rows]))
            if path.startswith("lanes/"):
                cols = rr.StateChange.columns(state=[r[1] for r in rows])
            else:
                cols = rr.Points2D.columns(
                    positions=np.asarray([r[1] for r in rows]),
                    colors=np.asarray([r[2] for r in rows], dtype=np.uint8),
                    radii=np.full(len(rows), 0.04, dtype=np.float32),
                )
            self.rec.send_columns(path, indexes=[times], columns=cols)
            rows.clear()
        if self._traces:
            self._traces.sort(key=lambda r: r[0])
            times = rr.TimeColumn(TIMELINE, sequence=np.asarray([r[0] for r in self._traces]))
            colours = np.asarray([r[1] for r in self._traces], dtype=np.uint8)
            n = len(self._traces)
            for path, k, radius in (("world/arm", 2, 0.01), ("world/ball_path", 3, 0.004)):
                cols = rr.LineStrips2D.columns(
                    strips=[r[k] for r in self._traces], colors=colours, radii=np.full(n, radius, dtype=np.float32)
                )
                self.rec.send_columns(path, indexes=[times], columns=cols)
            self._traces.clear()

    def _kind_index(self, kind: str) -> int:
        return [s.name for s in self.env.spaces].index(kind)

    def _log_regions(self, kind: str) -> None:
        """The leaves of one subspace as boxes; subspaces side by side (x offset 1.2 each)."""
        boxes = [(rid, lo, hi) for rid, (k, lo, hi) in sorted(self._leaves.items()) if k == kind]
        x0 = 1.2 * self._kind_index(kind)
        self.rec.log(
            f"regions/{kind}",
            rr.Boxes2D(
                mins=[(lo[0] + x0, *lo[1:]) for _, lo, _ in boxes],
                sizes=[[h - low for low, h in zip(lo, hi, strict=True)] for _, lo, hi in boxes],
                labels=[f"{kind} {rid}" for rid, _, _ in boxes],
            ),
        )

    def close(self) -> None:
        """Send the time series (columnar) and end the recording."""
        if self._closed:
            return
        self._closed = True
        if self._worker is not None:
            self._worker.close()
            self._drain()
        self._flush_rows()
        for path, (ts, vs) in sorted(self._series.items()):
            self.rec.send_columns(
                path,
                indexes=[rr.TimeColumn(TIMELINE, sequence=np.asarray(ts))],
                columns=rr.Scalars.columns(scalars=np.asarray(vs)),
            )
        self.rec.disconnect()


GRPC_PORT = 9876
WEB_PORT = 9090
_SERVER = None


def start_server(timeout: float = 30.0):
    """The Rerun gRPC server and web viewer, bound to loopback only (the rerun CLI of the wheel).

    Started once per process; it lives until the process ends. Returns the subprocess.
    """
    import shutil
    import socket
    import subprocess
    import sys
    import time
    from pathlib import Path

    global _SERVER
    if _SERVER is not None and _SERVER.poll() is None:
        return _SERVER
    exe = Path(sys.executable).parent / "rerun"
    cmd = str(exe) if exe.exists() else shutil.which("rerun")
    if cmd is None:
        raise RuntimeError("the rerun command (from the rerun-sdk wheel) is not on PATH")
    _SERVER = subprocess.Popen(
        [cmd, "--serve-web", "--bind", "127.0.0.1", "--port", str(GRPC_PORT), "--web-viewer-port", str(WEB_PORT)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if _SERVER.poll() is not None:
            raise RuntimeError(
                f"the rerun server exited (code {_SERVER.returncode}); is port {GRPC_PORT} or {WEB_PORT} in use?"
            )
        with socket.socket() as sock:
            if sock.connect_ex(("127.0.0.1", GRPC_PORT)) == 0:
                return _SERVER
        time.sleep(0.2)
    _SERVER.terminate()
    raise RuntimeError(f"the rerun server did not open 127.0.0.1:{GRPC_PORT} within {timeout:.0f} s")


def serve_until_interrupted(say) -> None:
    """Keep the loopback server up until Ctrl-C, then stop it."""
    import time

    say(
        f"serving on loopback: open http://127.0.0.1:{WEB_PORT}/?url=rerun%2Bhttp://127.0.0.1:{GRPC_PORT}/proxy (Ctrl-C to stop)"
    )
    try:
        while _SERVER is not None and _SERVER.poll() is None:
            time.sleep(1.0)
    except KeyboardInterrupt:
        pass
    finally:
        if _SERVER is not None and _SERVER.poll() is None:
            _SERVER.terminate()
            _SERVER.wait(timeout=10)


def recording(recording_id: str, mode: str, path=None) -> rr.RecordingStream:
    """An explicit recording stream for one run.

    Args:
        recording_id: names the recording (e.g. ``sgim-acts-s0-<config hash>``).
        mode: ``save`` (to ``path``, an .rrd), ``spawn`` (a native viewer; needs a display) or ``serve``
            (a Rerun gRPC server and the web viewer, bound to 127.0.0.1, see :func:`start_server`).
        path: the .rrd file for ``save``.
    """
    rec = rr.RecordingStream(APP_ID, recording_id=recording_id)
    bp = default_blueprint()
    if mode == "save":
        if path is None:
            raise ValueError("mode 'save' needs a path")
        from pathlib import Path

        Path(path).parent.mkdir(parents=True, exist_ok=True)
        rec.save(str(path), default_blueprint=bp)
    elif mode == "spawn":
        rec.spawn(default_blueprint=bp)
    elif mode == "serve":
        start_server()
        rec.connect_grpc(f"rerun+http://127.0.0.1:{GRPC_PORT}/proxy", default_blueprint=bp)
    else:
        raise ValueError(f"viewer mode must be save, spawn or serve, got {mode!r}")
    return rec
