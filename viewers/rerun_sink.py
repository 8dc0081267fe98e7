"""The Rerun view of a run: a sink that turns events into a Rerun recording (STYLE principles 6-8).

Entity paths and the layout are defined in :mod:`.blueprint`; colours in :mod:`.palette`; the table's
geometry in :mod:`.geometry`; the interest pictures in :mod:`.interest`; the animation in
:mod:`.animation`. Events are read by field name only. Every row is buffered (:mod:`.rows`) and sent with
the columnar API at evaluations: in a live run at most every :data:`LIVE_SEND_EVERY` seconds (a live
viewer lags by that, or one evaluation period); when replaying an archive (``deterministic``) at fixed
movement counts, waiting for the trace worker, so that the recording is a function of the event stream
alone (no row goes through the SDK's batcher, whose chunks are cut by a wall-clock timer). Static content
is sent once, with the columnar API too.

The recording is a view: it can be regenerated from the archive at any time (``sgim-repro view``), and
is never the record.
"""

from __future__ import annotations

import math
import time
from collections import defaultdict
from collections.abc import Mapping
from typing import Any

import numpy as np
import rerun as rr

from ..events import EVENT_TYPES, Event
from . import blueprint as bp
from .animation import Animator, Segment, motion_of, parse_episodes, teacher_body_env
from .blueprint import ANIMATION, APP_ID, TIMELINE, RunView, default_blueprint
from .geometry import arm_bounds, display, legend_positions, outline
from .interest import InterestTable, Leaf, heat_map
from .palette import (
    BLACK,
    GREY,
    KIND_HEX,
    STRATEGY_HEX,
    TEACHER_HEX,
    Palette,
    rgb,
)
from .rows import Rows, send_static, u8
from .shares import (
    CHART_WIDTH,
    INTEREST_VALUES,
    SHARE_WINDOWS,
    Rolling,
    Window,
    WindowShares,
    log10_error,
    share_image,
    share_window,
)

__all__ = ["APP_ID", "HANDLERS", "TIMELINE", "RerunSink", "recording", "serve_until_interrupted", "start_server"]

# Radii: negative values are screen points (rerun's convention), so that points stay visible at any zoom.

#: the learner's arm in the animation (the teacher's body has the teacher's colour)
LEARNER = (64, 64, 64)
#: what ``trace`` may be
TRACES = ("sampled", "first", "all", "none")
#: ``trace="sampled"``: movements between two movements re-executed for the table's arm and ball path (each
#: costs about one movement of simulation, in the trace worker: every episode's first would be a tenth
#: of a run's computing on another core, which a shared machine does not have to spare)
TRACE_EVERY = 50
#: seconds between two sends of a live run at least (each send has a fixed cost per entity; a live view
#: lags by the larger of this and one evaluation period)
LIVE_SEND_EVERY = 2.0
#: movements between two pictures of the interest (heat map, regions pane) when no region was split
PICTURE_EVERY = 100
#: boxes of the regions pane smaller than this (normalised) in a dimension are labelled on hover only
LABEL_MIN_SIZE = 0.07
#: the share chart's outcome-type strip, below the strategy bars (display y, the bars span -1..0)
KIND_STRIP = (0.16, 0.36)
#: pixel rows of the strategy share image (a share's resolution: 0.5%); the outcome-type strip has a fifth
SHARE_ROWS = 200


class RerunSink:
    """Logs a run's events to a Rerun recording.

    Args:
        rec: an explicit recording stream (never the global one).
        world: the run's world (for drawing, and to re-execute movements for their paths).
        trace: movements re-executed and drawn with the arm and ball path on the table: ``"sampled"``
            (the first of an episode, at most one every :data:`TRACE_EVERY` movements: the default, cheap
            enough for a live run), ``"first"`` (the first of each episode), ``"all"`` or ``"none"``.
        trace_in_worker: re-execute them in a separate process (the second core of a 2-core machine), so
            that drawing paths does not slow a live run; ``None``: when the machine has 2+ cores. The worker
            rebuilds the environment from ``env_spec`` (:func:`~sgim_repro.env.rebuild.rebuild_env`); an
            environment it cannot rebuild is traced in this process (the log says why).
        env_spec: ``(name or import path, options)`` that :func:`~sgim_repro.env.factory.build_env` rebuilds
            the world's environment from; None: :func:`~sgim_repro.env.factory.env_spec` (known for the
            built-in arms and for anything built from an import path in this process).
        animate: episodes animated on the ``animation`` timeline: ``"auto"``, ``"none"`` or numbers
            (``"3,40"``); see :class:`~.animation.Animator`.
        run: the run's label and entity-path prefix (several runs in one recording); default: no prefix.
        close_recording: :meth:`close` ends the recording (False when several sinks share it).
        flush_every: movements between two sends (at an evaluation); 0: at every evaluation, or in a live
            run (not ``deterministic``) at the first evaluation :data:`LIVE_SEND_EVERY` seconds after the last
            send. Replaying an archive sends larger, fewer chunks.
        deterministic: at each send, wait for the trace worker to answer every movement submitted, so that
            the recording is a function of the events alone (``sgim-repro view`` sets it). A live run does
            not wait (the view must not slow the run): its traces arrive at the next send after they are
            computed, so two recordings of one run may split them differently between chunks.
    """

    def __init__(
        self,
        rec: rr.RecordingStream,
        world,
        *,
        trace: str = "sampled",
        trace_in_worker: bool | None = None,
        animate: str = "auto",
        run: RunView | None = None,
        close_recording: bool = True,
        flush_every: int = 0,
        deterministic: bool = False,
        env_spec: tuple[str, Mapping[str, Any]] | None = None,
    ) -> None:
        if trace not in TRACES:
            raise ValueError(f"trace must be one of {', '.join(TRACES)}, got {trace!r}")
        import os

        self.rec, self.world, self.trace = rec, world, trace
        self.run = run or RunView("run")
        self.close_recording = close_recording
        self.flush_every = flush_every
        self.deterministic = deterministic
        self._flushed_at = 0
        self._flushed_clock = -math.inf
        self._episodes = parse_episodes(animate)
        if trace_in_worker is None:
            trace_in_worker = (os.cpu_count() or 1) > 1 and trace != "none"
        self._notes: list[str] = []  # said in the log after the run's first line
        self._worker = self._start_worker(world.env, env_spec) if trace_in_worker and trace != "none" else None
        self.env = world.env
        self.polar = getattr(self.env, "name", "") == "tabletop"
        self._anim_bounds = arm_bounds(self.env)
        self.kinds = tuple(s.name for s in self.env.spaces)
        self.strategy_colour = Palette(STRATEGY_HEX)
        self.kind_colour = Palette(KIND_HEX)
        self.strategies: tuple[str, ...] = ()
        self.interest = InterestTable(self.kinds, [s.dim for s in self.env.spaces], ())
        self.animator = Animator("none")
        self._teacher_envs: dict[int, object] = {}
        self._rows: dict[tuple[str, str], Rows] = {}
        self._series: dict[str, tuple[list[int], list[float]]] = defaultdict(lambda: ([], []))
        self._series_style: list[tuple[str, tuple[int, int, int], float, str]] = []
        self._styled: set[str] = set()
        self._colour_of: dict[int, tuple[int, int, int]] = {}
        self._pending: dict[int, tuple[float, ...]] = {}  # submitted to the worker, not answered yet
        self._traces: list[tuple] = []
        self._strategy = ""
        self._first_of_episode = False
        self._movements = 0
        self._interest_dirty: int | None = None
        self._outcomes: Rows | None = None
        self._traced_at = -TRACE_EVERY
        self._last_best: dict[str, float] = {}
        self._split_since = False
        self._picture_at = -PICTURE_EVERY
        self._picture_due: int | None = None  # a picture skipped since the last one
        self._traced_any = False
        self._untraceable = False  # the environment gives no traces: nothing more is re-executed
        self.budget = 0
        self._strategy_shares = WindowShares(share_window(0))
        self._kind_shares = WindowShares(share_window(0))
        self._shares_done = False
        self._windows: dict[str, list[Window]] = {"strategy": [], "kind": []}
        self._distance_styled: set[str] = set()
        self._competence = Rolling()
        self._interest_mean = Rolling(INTEREST_VALUES)
        self._closed = False

    def _start_worker(self, env, given: tuple[str, Mapping[str, Any]] | None):
        """The trace worker for ``env``, or None (tracing in this process; :attr:`_notes` says why)."""
        from sgim_repro.env.factory import env_spec
        from sgim_repro.env.rebuild import rebuild_recipe

        from .trace_worker import TraceWorker

        spec = given if given is not None else env_spec(env)
        if spec is None:
            self._notes.append(
                f"trace worker: this {type(env).__name__} was not built from a name or an import path "
                "(sgim_repro.env.factory.build_env), so no other process can rebuild it; tracing in this process"
            )
            return None
        try:
            return TraceWorker(rebuild_recipe(*spec))
        except OSError as exc:
            self._notes.append(f"trace worker: not started ({exc}); tracing in this process")
            return None

    # ----- helpers -------------------------------------------------------------------------------
    def path(self, rel: str) -> str:
        """The entity path of ``rel`` in this run's prefix."""
        return self.run.prefix + rel

    def xy(self, value) -> tuple[float, float]:
        """A value of the outcome space as a point on the table, in display coordinates (metres; y is
        negated because Rerun's 2D views point y down)."""
        v = (*value, 0.0, 0.0)
        if self.polar:
            a, d = v[0], v[1]
            return d * math.cos(a), -d * math.sin(a)
        return float(v[0]), -float(v[1])

    def _rows_of(self, rel: str, archetype, timeline: str = TIMELINE, key: str = "") -> Rows:
        """The row buffer of one entity (and archetype: ``key`` tells two buffers of one entity apart)."""
        k = (self.path(rel), key)
        if k not in self._rows:
            self._rows[k] = Rows(archetype, timeline, duration=timeline == ANIMATION)
        return self._rows[k]

    def _point(self, t: int, rel: str, v: float, colour, width: float = 1.5, name: str | None = None) -> None:
        key = self.path(rel)
        if key not in self._styled:
            self._styled.add(key)
            self._series_style.append((key, colour, width, name or rel.rsplit("/", 1)[-1]))
        ts, vs = self._series[key]
        ts.append(t)
        vs.append(float(v))

    # ----- static content ------------------------------------------------------------------------
    def _start(self, ev) -> None:
        rec = self.rec
        self.strategies = tuple(ev.strategies)
        for s in self.strategies:
            self.strategy_colour(s)
        self.interest = InterestTable(self.kinds, [s.dim for s in self.env.spaces], self.strategies)
        budget = int((ev.config or {}).get("movements", 0) or 0) if isinstance(ev.config, dict) else 0
        self.animator = Animator(self._episodes, budget)
        for s in self.env.spaces:
            send_static(
                rec,
                self.path(f"{bp.WORLD}/subspace/{s.name}"),
                rr.LineStrips2D.columns(strips=[self._outline(s)], colors=u8([GREY]), radii=[-1.0]).partition([1]),
            )
        for kind, pts in self.world.benchmark.items():
            send_static(
                rec,
                self.path(f"{bp.WORLD}/benchmark/{kind}"),
                rr.Points2D.columns(
                    positions=[self.xy(p) for p in pts], colors=u8([BLACK] * len(pts)), radii=[-2.0] * len(pts)
                ).partition([len(pts)]),
            )
        for n, t in enumerate(self.world.teachers, start=1):
            demos = list(getattr(t, "demos", ()))
            colour = rgb(TEACHER_HEX.get(n, "#7f7f7f"))
            send_static(
                rec,
                self.path(f"{bp.WORLD}/teachers/{getattr(t, 'name', f'teacher-{n}')}"),
                rr.Points2D.columns(
                    positions=[self.xy(d.outcome) for d in demos],
                    colors=u8([colour] * len(demos)),
                    radii=[-2.0] * len(demos),
                ).partition([len(demos)]),
            )
        self.budget = budget
        self._strategy_shares = WindowShares(share_window(budget))
        self._kind_shares = WindowShares(share_window(budget))
        self._legend()
        self._share_chart()
        # the regions pane's subspace titles
        send_static(
            rec,
            self.path(f"{bp.REGIONS}/titles"),
            rr.Points2D.columns(
                positions=[(1.2 * i + 0.5, -0.08) for i in range(len(self.kinds))],
                labels=list(self.kinds),
                colors=u8([self.kind_colour(k) for k in self.kinds]),
                radii=[0.0] * len(self.kinds),
                show_labels=[True] * len(self.kinds),
            ).partition([len(self.kinds)]),
        )
        self._text(0, f"{ev.algorithm} seed {ev.seed}: config {ev.config_hash}, world {ev.world_data_hash}")
        for note in self._notes:
            self._text(0, note)
        self._notes.clear()
        self._regions(0)

    def _outline(self, s) -> np.ndarray:
        return outline(s, self.polar)

    def _legend(self) -> None:
        """The table's colour legend (static): the outcomes' strategy colours, the benchmark, the teachers'
        demonstrations, the goal; coloured text in the room :func:`~.geometry.table_bounds` keeps on the left."""
        lines = [("outcomes:", (60, 60, 60))]
        lines += [(s, self.strategy_colour(s)) for s in self.strategies]
        if self.world.benchmark:
            lines.append(("benchmark", BLACK))
        for n in range(1, len(self.world.teachers) + 1):
            lines.append((f"teacher {n} demos", rgb(TEACHER_HEX.get(n, "#7f7f7f"))))
        lines.append(("goal: big dot", (60, 60, 60)))
        if self.trace != "none":
            lines.append(("arm: traced", (60, 60, 60)))
        pos = legend_positions(self.env, len(lines))
        send_static(
            self.rec,
            self.path(bp.LEGEND),
            rr.Points2D.columns(
                positions=pos,
                labels=[text for text, _ in lines],
                colors=u8([c for _, c in lines]),
                radii=[0.0] * len(lines),
                show_labels=[True] * len(lines),
            ).partition([len(lines)]),
        )

    def _share_chart(self) -> None:
        """The share chart's frame (static): axes, ticks, the names of the strategies and outcome types."""
        w = CHART_WIDTH
        k0, k1 = KIND_STRIP
        axes = [np.array([(0.0, -1.0), (0.0, 0.0), (w, 0.0)])]
        axes += [np.array([(-0.03, -f), (0.0, -f)]) for f in (0.25, 0.5, 0.75, 1.0)]
        axes += [np.array([(f * w, 0.0), (f * w, 0.03)]) for f in (0.25, 0.5, 0.75, 1.0)]
        axes += [np.array([(0.0, k0), (0.0, k1)])]
        send_static(
            self.rec,
            self.path(f"{bp.SHARES}/axes"),
            rr.LineStrips2D.columns(strips=axes, colors=u8([GREY] * len(axes)), radii=[-0.75] * len(axes)).partition(
                [len(axes)]
            ),
        )
        grey = (60, 60, 60)
        budget = self.budget or self._strategy_shares.width * SHARE_WINDOWS  # no budget known: 40 windows
        texts = [(-0.12, -f, f"{100 * f:.0f}%", grey) for f in (0.0, 0.5, 1.0)]
        texts += [(f * w, 0.08, f"{round(f * budget):,}", grey) for f in (0.0, 0.25, 0.5, 0.75, 1.0)]
        texts.append((w / 2, -1.1, f"share of episodes, windows of {self._strategy_shares.width:,} movements", grey))
        n = max(len(self.strategies), 1)
        texts += [(w + 0.3, -(i + 0.5) / n, s, self.strategy_colour(s)) for i, s in enumerate(self.strategies)]
        texts.append((-0.16, (k0 + k1) / 2, "type", grey))
        m = max(len(self.kinds), 1)
        texts += [(w + 0.3, k0 + (k1 - k0) * (i + 0.5) / m, k, self.kind_colour(k)) for i, k in enumerate(self.kinds)]
        send_static(
            self.rec,
            self.path(f"{bp.SHARES}/labels"),
            rr.Points2D.columns(
                positions=[(x, y) for x, y, _, _ in texts],
                labels=[t for _, _, t, _ in texts],
                colors=u8([c for _, _, _, c in texts]),
                radii=[0.0] * len(texts),
                show_labels=[True] * len(texts),
            ).partition([len(texts)]),
        )

    def _share_bars(self, windows: list[Window], which: str) -> None:
        """The stacked bars of every window closed so far, as one image (strategies: 0..1 upwards; outcome
        types: the strip below), redrawn when windows close (the latest at the cursor: the choices so far)."""
        if not windows:
            return
        done = self._windows[which]
        done.extend(windows)
        strategies = which == "strategy"
        labels, colour = (self.strategies, self.strategy_colour) if strategies else (self.kinds, self.kind_colour)
        width = self._strategy_shares.width
        columns = max(-(-(self.budget or width * SHARE_WINDOWS) // width), len(done))
        height = SHARE_ROWS if strategies else SHARE_ROWS // 5
        img = share_image(done, labels, colour, columns, height)
        top, span = (-1.0, 1.0) if strategies else (KIND_STRIP[0], KIND_STRIP[1] - KIND_STRIP[0])
        t = done[-1].end
        self._rows_of(f"{bp.SHARES}/{which}", rr.Image).add(
            t,
            buffer=[img.tobytes()],
            format=[rr.components.ImageFormat(width=columns, height=height, color_model="RGB", channel_datatype="U8")],
        )
        self._rows_of(f"{bp.SHARES}/{which}", rr.Transform3D, key="transform").add(
            t, translation=[(0.0, top, 0.0)], scale=[(CHART_WIDTH / columns, span / height, 1.0)]
        )

    def _finish_shares(self, movements: int) -> None:
        """Close the last share windows at the run's end (once)."""
        if self._shares_done:
            return
        self._shares_done = True
        for shares, which in ((self._strategy_shares, "strategy"), (self._kind_shares, "kind")):
            last = shares.finish(movements)
            if last is not None:
                self._share_bars([last], which)

    def _text(self, t: int, text: str) -> None:
        self._rows_of(bp.LOG, rr.TextLog).add(t, text=[text])

    # ----- the sink protocol ----------------------------------------------------------------------
    def emit(self, event: Event) -> None:
        """Log one event with its type's handler (``_on_<type name>``; :data:`HANDLERS`).

        Raises:
            TypeError: an event of a type that has no handler (not one of :data:`~sgim_repro.events.EVENT_TYPES`).
        """
        handler = HANDLERS.get(type(event))
        if handler is None:
            raise TypeError(
                f"the Rerun sink has no handler for {type(event).__name__} events "
                f"(expected one of {', '.join(t.__name__ for t in HANDLERS)})"
            )
        handler(self, event)

    def _on_RunStarted(self, ev) -> None:
        self._start(ev)

    def _on_Decision(self, ev) -> None:
        self._snapshot_interest()
        self._strategy = ev.strategy
        self._first_of_episode = True
        t = ev.movements_before
        colour = self.strategy_colour(ev.strategy)
        self._share_bars(self._strategy_shares.add(t, ev.strategy), "strategy")
        self._share_bars(self._kind_shares.add(t, ev.kind), "kind")
        self._rows_of(bp.GOAL, rr.Points2D).add(t, positions=[self.xy(ev.goal)], colors=[colour], radii=[-5.0])
        self.animator.decision(ev.episode, ev.movements_before, ev.strategy, self.xy(ev.goal))

    def _on_Demonstration(self, ev) -> None:
        colour = rgb(TEACHER_HEX.get(ev.teacher, "#7f7f7f"))
        self._rows_of(bp.DEMONSTRATION, rr.Points2D).add(
            ev.movements_before, positions=[self.xy(ev.outcome)], colors=[colour], radii=[-5.0]
        )
        self.animator.demonstration(ev.teacher, ev.policy, self.xy(ev.outcome))

    def _on_Movement(self, ev) -> None:
        colour = self.strategy_colour(self._strategy)
        self._movements = ev.index + 1
        rows = self._outcomes or self._rows_of(bp.OUTCOMES, rr.Points2D)
        self._outcomes = rows
        rows.times.append(ev.index)  # Rows.add, inlined: this runs once per movement
        rows.lengths.append(1)
        rows.values["positions"].append(self.xy(ev.value))
        rows.values["colors"].append(colour)
        rows.values["radii"].append(-1.0)
        if not self._untraceable and (
            self.trace == "all"
            or (
                self._first_of_episode
                and (self.trace == "first" or (self.trace == "sampled" and ev.index - self._traced_at >= TRACE_EVERY))
            )
        ):
            self._traced_at = ev.index
            self._draw_movement(ev, colour)
        if self.animator.wants() and not self._untraceable:
            self._animate(ev)
        self._first_of_episode = False

    def _on_EpisodeCompetence(self, ev) -> None:
        mean = self._competence.add(ev.strategy, ev.competence)
        self._point(ev.movements_after, f"{bp.COMPETENCE}/{ev.strategy}", mean, self.strategy_colour(ev.strategy))

    def _on_InterestUpdate(self, ev) -> None:
        t = self._movements
        self.interest.update(ev.region, ev.strategy, ev.interest)
        self._interest_dirty = t

    def _on_RegionSplit(self, ev) -> None:
        t = self._movements
        self.interest.split(
            ev.parent,
            ev.kind,
            Leaf(ev.left, ev.kind, tuple(ev.left_low), tuple(ev.left_high)),
            Leaf(ev.right, ev.kind, tuple(ev.right_low), tuple(ev.right_high)),
        )
        self._interest_dirty = t
        self._split_since = True
        self._text(
            t, f"split region {ev.parent} ({ev.kind}) at dim {ev.dim} = {ev.value:.3f} into {ev.left} and {ev.right}"
        )

    def _on_Evaluation(self, ev) -> None:
        t = ev.movements_after
        for kind, err in sorted(ev.errors.items()):
            self._point(t, f"{bp.ERROR}/{kind}", log10_error(err), self.kind_colour(kind))
        self._point(t, f"{bp.ERROR}/mean", log10_error(ev.mean_error), self.kind_colour("mean"), width=3.0)
        x = t / max(self.budget, t, 1) * CHART_WIDTH
        self._rows_of(f"{bp.SHARES}/cursor", rr.LineStrips2D).add(
            t, strips=[np.array([(x, -1.02), (x, KIND_STRIP[1] + 0.02)])], colors=[(30, 30, 30)], radii=[-1.0]
        )
        if ev.movements_after - self._flushed_at >= self.flush_every and (
            self.deterministic or time.monotonic() - self._flushed_clock >= LIVE_SEND_EVERY
        ):
            self._flushed_at, self._flushed_clock = ev.movements_after, time.monotonic()
            self._flush()

    def _on_TeachRequest(self, ev) -> None:
        self._text(ev.movements_before, f"asked the person (teacher {ev.teacher}) for {ev.request} of a {ev.kind}")

    def _on_TeachPreview(self, ev) -> None:
        """A person's trial movement is not the learner's: not drawn (the page animated it; the record keeps it)."""

    def _on_TeachAnswer(self, ev) -> None:
        what = f"a {ev.kind}" if ev.answer == "demonstration" else ev.answer
        self._text(self._movements, f"the person answered request {ev.request_id}: {what} after {ev.response_time:g} s")

    def _on_RunFinished(self, ev) -> None:
        self._finish_shares(ev.movements)
        self._text(ev.movements, f"finished: {ev.movements} movements, final error {ev.final_mean_error:.4f}")

    # ----- interest: the heat map, the regions pane, the best interest of each strategy --------------
    def _snapshot_interest(self, *, force: bool = False) -> None:
        """Log the interest as it is after the last change: at each change of a strategy's best (its largest
        interest over the current regions), the mean of its last :data:`~.shares.INTEREST_VALUES` bests; and
        the heat map and regions pane (after a split, and otherwise at most every :data:`PICTURE_EVERY`
        movements; ``force``: now)."""
        t, self._interest_dirty = self._interest_dirty, None
        if t is None:
            return
        table = self.interest
        for s, v in sorted(table.best_by_strategy().items()):
            if self._last_best.get(s) != v:
                self._last_best[s] = v
                mean = self._interest_mean.add(s, v)
                self._point(t, f"{bp.INTEREST_BY_STRATEGY}/{s}", mean, self.strategy_colour(s), width=2.0)
        if not (force or self._split_since or t - self._picture_at >= PICTURE_EVERY):
            self._picture_due = t
            return
        self._split_since, self._picture_at, self._picture_due = False, t, None
        hm = heat_map(table, self.strategy_colour)
        h, w = hm.image.shape[:2]
        self._rows_of(f"{bp.INTEREST_MAP}/cells", rr.Image).add(
            t,
            buffer=[hm.image.tobytes()],
            format=[rr.components.ImageFormat(width=w, height=h, color_model="RGB", channel_datatype="U8")],
        )
        self._rows_of(f"{bp.INTEREST_MAP}/cells", rr.Transform3D, key="transform").add(
            t, scale=[(hm.scale[0], hm.scale[1], 1.0)]
        )
        self._rows_of(f"{bp.INTEREST_MAP}/labels", rr.Points2D).add(
            t,
            positions=[(x, y) for x, y, _, _ in hm.labels],
            labels=[text for _, _, text, _ in hm.labels],
            colors=u8([c for _, _, _, c in hm.labels]),
            radii=[0.0] * len(hm.labels),
            show_labels=[True] * len(hm.labels),
        )
        self._regions(t)

    def _regions(self, t: int) -> None:
        """The current regions as boxes (colour: their most interesting strategy), subspaces side by side."""
        by_kind: dict[str, list[Leaf]] = defaultdict(list)
        for leaf in self.interest.columns():
            by_kind[leaf.kind].append(leaf)
        for i, kind in enumerate(self.kinds):
            leaves = by_kind.get(kind, [])
            x0 = 1.2 * i
            mins, sizes, colours, names, centres, shown = [], [], [], [], [], []
            for leaf in leaves:
                lo, hi = (*leaf.low, 0.0)[:2], (*leaf.high, 1.0)[:2]  # a 1-D subspace: full height
                mins.append((x0 + lo[0], 1.0 - hi[1]))
                size = (hi[0] - lo[0], hi[1] - lo[1])
                sizes.append(size)
                best = self.interest.best_strategy(leaf.id)
                colours.append(self.strategy_colour(best) if best else GREY)
                names.append(f"{kind} {leaf.id}" + (f": {best}" if best else ""))
                if min(size) >= LABEL_MIN_SIZE:
                    centres.append((x0 + lo[0] + size[0] / 2, 1.0 - hi[1] + size[1] / 2))
                    shown.append(str(leaf.id))
            self._rows_of(f"{bp.REGIONS}/{kind}/boxes", rr.Boxes2D).add(
                t,
                centers=[(m[0] + z[0] / 2, m[1] + z[1] / 2) for m, z in zip(mins, sizes, strict=True)],
                half_sizes=[(z[0] / 2, z[1] / 2) for z in sizes],
                colors=u8(colours) if colours else np.zeros((0, 3), np.uint8),
                labels=names,
                show_labels=[False] * len(mins),
                radii=[-1.0] * len(mins),
            )
            self._rows_of(f"{bp.REGIONS}/{kind}/labels", rr.Points2D).add(
                t,
                positions=centres,
                labels=shown,
                colors=u8([(60, 60, 60)] * len(shown)) if shown else np.zeros((0, 3), np.uint8),
                radii=[0.0] * len(shown),
                show_labels=[True] * len(shown),
            )

    # ----- traced movements: the table's arm, and the animation ------------------------------------
    def _draw_movement(self, ev, colour) -> None:
        if self._worker is not None:
            self._colour_of[ev.index] = colour
            self._pending[ev.index] = ev.policy
            try:
                self._worker.submit(ev.index, ev.policy)
                return
            except OSError as exc:  # the child died: draw in this process from now on
                self._stop_worker(f"trace worker stopped ({exc}); tracing in process")
                self._colour_of.pop(ev.index, None)
                self._pending.pop(ev.index, None)
        from .trace_worker import trace_of

        tr = trace_of(self.env, ev.policy, ev.index)
        if tr is not None:
            self._traces.append((ev.index, colour, *tr))
            self._traced_any = True
        else:
            self._untraced(ev.index)

    def _untraced(self, index: int) -> None:
        """Movement ``index`` came back without a trace: if none ever had one, say so once and stop asking."""
        if self._traced_any or self._untraceable:
            return
        self._untraceable = True
        self._text(
            index,
            f"no traces: {getattr(self.env, 'name', type(self.env).__name__)}'s execute(policy, rng, trace=True) "
            f"returned no Trace (movement {index}), so the table draws no arm or ball path and no episode is "
            "animated; no movement is re-executed for them from now on",
        )

    def _stop_worker(self, why: str) -> None:
        """The worker failed: say so in the log, reap it, trace in this process from now on."""
        import contextlib

        self._text(self._movements, why)
        worker, self._worker = self._worker, None
        if worker is not None:
            with contextlib.suppress(OSError, ValueError):
                worker.close()

    def _collect(self, wait: bool) -> None:
        """The traces the worker has answered so far; with ``wait``, all of those submitted (so that what a
        flush sends does not depend on timing)."""
        if self._worker is None:
            return
        try:
            answers = self._worker.collect(wait=wait)
        except OSError as exc:
            self._stop_worker(f"trace worker stopped ({exc}); tracing in process")
            from .trace_worker import trace_of

            answers = [(i, *(trace_of(self.env, p, i) or (None, None))) for i, p in sorted(self._pending.items())]
        for index, joints, ball in answers:
            self._pending.pop(index, None)
            colour = self._colour_of.pop(index, BLACK)
            if joints is not None:
                self._traces.append((index, colour, joints, ball))
                self._traced_any = True
            else:
                self._untraced(index)

    def _execute(self, env, policy, index: int):
        rng = None if env.deterministic else np.random.default_rng(index)
        try:
            o = env.execute(np.asarray(policy, dtype=np.float64), rng, trace=True)
        except (ValueError, TypeError):
            return None
        return None if o.trace is None else motion_of(o.trace, display)

    def _animate(self, ev) -> None:
        req = self.animator.teacher_request()
        if req is not None:
            teacher, policy = req
            if teacher not in self._teacher_envs:
                teachers = list(self.world.teachers)
                t = teachers[teacher - 1] if 0 < teacher <= len(teachers) else None
                self._teacher_envs[teacher] = teacher_body_env(self.env, t) if t is not None else None
            tenv = self._teacher_envs[teacher]
            self.animator.teacher_motion(self._execute(tenv, policy, ev.index) if tenv is not None else None)
        motion = self._execute(self.env, ev.policy, ev.index)
        if motion is None:
            self._untraced(ev.index)
            return
        self._log_segment(self.animator.add(ev.index, motion))

    def _log_segment(self, seg: Segment) -> None:
        """Rows of one animated movement on the animation timeline, then a blank after its end."""
        tc = rgb(TEACHER_HEX.get(seg.teacher_id or 0, "#7f7f7f"))
        parts = [("learner", seg.learner, LEARNER, f"learner ({seg.strategy})")]
        if seg.teacher is not None:
            parts.append(("teacher", seg.teacher, tc, f"teacher {seg.teacher_id}'s body"))
        ends = []
        for who, mo, colour, label in parts:
            n, m = len(mo.times), len(mo.ball_times)
            if seg.goal is not None and m:
                d = np.hypot(*(np.asarray(mo.ball) - np.asarray(seg.goal)).T)
                series = "learner" if who == "learner" else f"teacher-{seg.teacher_id}"
                if series not in self._distance_styled:
                    self._distance_styled.add(series)
                    send_static(
                        self.rec,
                        self.path(f"{bp.ANIM_DISTANCE}/{series}"),
                        rr.SeriesLines.columns(
                            colors=u8([colour]),
                            widths=[2.0],
                            names=["learner's ball" if who == "learner" else f"teacher {seg.teacher_id}'s ball"],
                        ).partition([1]),
                    )
                dist = self._rows_of(f"{bp.ANIM_DISTANCE}/{series}", rr.Scalars, ANIMATION)
                dist.extend((seg.start + mo.ball_times).tolist(), scalars=d.tolist())
                dist.add(
                    seg.end + 0.25, scalars=[]
                )  # cleared: a gap before the next segment (NaN != NaN in rrd compare)
                ends.append(f"{d[-1]:.2f} m" if who == "learner" else f"teacher {seg.teacher_id}'s {d[-1]:.2f} m")
            self._rows_of(f"{bp.ANIM}/{who}/arm", rr.LineStrips2D, ANIMATION).extend(
                (seg.start + mo.times).tolist(),
                strips=list(mo.joints),
                colors=[colour] * n,
                radii=[0.012] * n,
                labels=[label] * n,
            )
            self._rows_of(f"{bp.ANIM}/{who}/ball", rr.Points2D, ANIMATION).extend(
                (seg.start + mo.ball_times).tolist(), positions=mo.ball.tolist(), colors=[BLACK] * m, radii=[0.03] * m
            )
            self._rows_of(f"{bp.ANIM}/{who}/ball_path", rr.LineStrips2D, ANIMATION).add(
                seg.start, strips=[mo.ball], colors=u8([colour]), radii=[-1.0]
            )  # the whole path from the start: where the ball is going
            rel = self._rows_of(f"{bp.ANIM}/{who}/release", rr.Points2D, ANIMATION)
            rel.add(
                seg.start + float(mo.ball_times[mo.release]) if len(mo.ball_times) else seg.start,
                positions=[mo.ball[mo.release]],
                colors=u8([colour]),
                radii=[0.025],
                labels=["release"],
            )
        self._rows_of(bp.ANIM_LOG, rr.TextLog, ANIMATION).add(seg.start, text=[segment_line(seg, ends)])
        x0, x1, y0, y1 = self._anim_bounds
        marks = [
            ("caption", ((x0 + x1) / 2, y0 + 0.06 * (y1 - y0)), seg.caption, (60, 60, 60), 0.0),
            ("goal", seg.goal, "goal", self.strategy_colour(seg.strategy), 0.04),
            ("demonstrated", seg.demonstrated, "demonstrated outcome", tc, 0.04),
        ]
        for name, pos, text, colour, radius in marks:
            if pos is not None:
                self._rows_of(f"{bp.ANIM}/{name}", rr.Points2D, ANIMATION).add(
                    seg.start, positions=[pos], colors=u8([colour]), radii=[radius], labels=[text]
                )
        # blank every animation entity after the segment, so that nothing of it lingers into the next
        blank = seg.end + 0.25
        for who in ("learner", "teacher"):
            for name, arch in (
                ("arm", rr.LineStrips2D),
                ("ball", rr.Points2D),
                ("ball_path", rr.LineStrips2D),
                ("release", rr.Points2D),
            ):
                rows = self._rows_of(f"{bp.ANIM}/{who}/{name}", arch, ANIMATION)
                if arch is rr.LineStrips2D:
                    rows.add(blank, strips=[])
                else:
                    rows.add(blank, positions=[])
        for name in ("caption", "goal", "demonstrated"):
            self._rows_of(f"{bp.ANIM}/{name}", rr.Points2D, ANIMATION).add(blank, positions=[])

    # ----- sending ---------------------------------------------------------------------------------
    def _flush(self, *, last: bool = False) -> None:
        """Send every buffered row with the columnar API (deterministic: waits for the trace worker)."""
        if last and self._interest_dirty is None and self._picture_due is not None:
            self._interest_dirty = self._picture_due  # the last picture of the run is never skipped
        self._snapshot_interest(force=last)
        self._collect(wait=self.deterministic or last)
        if self._traces:
            self._traces.sort(key=lambda r: r[0])
            arm = self._rows_of(bp.ARM, rr.LineStrips2D)
            path = self._rows_of(bp.BALL_PATH, rr.LineStrips2D)
            for index, colour, joints, ball in self._traces:
                arm.add(index, strips=[display(joints)], colors=u8([colour]), radii=[-2.5])
                path.add(index, strips=[display(ball)], colors=u8([colour]), radii=[-1.0])
            self._traces.clear()
        for key, colour, width, name in self._series_style:
            send_static(
                self.rec, key, rr.SeriesLines.columns(colors=u8([colour]), widths=[width], names=[name]).partition([1])
            )
        self._series_style.clear()
        for key, (ts, vs) in sorted(self._series.items()):
            if ts:
                self.rec.send_columns(
                    key,
                    indexes=[rr.TimeColumn(TIMELINE, sequence=np.asarray(ts, dtype=np.int64))],
                    columns=rr.Scalars.columns(scalars=np.asarray(vs, dtype=np.float64)),
                )
                self._series[key] = ([], [])
        for (path, _), rows in sorted(self._rows.items()):
            rows.send(self.rec, path)

    def close(self) -> None:
        """Send what is left and, unless the recording is shared, end it."""
        if self._closed:
            return
        self._closed = True
        self._finish_shares(self._movements)  # a cut archive has no RunFinished
        self._flush(last=True)
        if self._worker is not None:
            self._worker.close()
            self._worker = None
        if self.close_recording:
            self.rec.disconnect()


def segment_line(seg: Segment, ends: list[str]) -> str:
    """The animation log's line for an animated movement: where the balls end, then the caption."""
    where = f"the ball ends {ends[0]} from the goal" + (f" ({ends[1]}); " if len(ends) > 1 else "; ") if ends else ""
    return f"movement {seg.movement}: {where}episode {seg.episode} ({seg.strategy}), attempt {seg.attempt}"


#: Each event type's handler: the sink's ``_on_<type name>`` method (one for every type of the record: a type
#: without one fails here, at import).
HANDLERS = {cls: getattr(RerunSink, f"_on_{cls.__name__}") for cls in EVENT_TYPES}


def recording(
    recording_id: str,
    mode: str,
    path=None,
    *,
    runs=None,
    server=None,
    connect: str | None = None,
    timeline: str = TIMELINE,
    animate: bool = True,
):
    """An explicit recording stream for one run (or several, see ``runs``), with the default blueprint.

    Args:
        recording_id: names the recording (e.g. ``sgim-acts-s0-<config hash>``).
        mode: ``save`` (to ``path``, an .rrd), ``spawn`` (a native viewer; needs a display), ``serve``
            (to ``server``, a :class:`~.serve.Server`; by default one started on loopback) or ``connect``
            (to the viewer or server at ``connect``, a ``rerun+http://HOST:PORT/proxy`` URL).
        path: the .rrd file for ``save``.
        runs: the :class:`~.blueprint.RunView` of each run the recording will hold (default: one, no prefix).
        timeline: the timeline the viewer starts on (``movement`` or ``animation``).
        animate: whether episodes are animated (the layout then has an animation tab per run).

    The stream sends no wall-clock properties (no start time): the same events give the same recording.
    """
    rec = rr.RecordingStream(APP_ID, recording_id=recording_id, send_properties=False)
    rec.send_recording_name(recording_id)
    layout = default_blueprint(runs, timeline, animate=animate)
    if mode == "save":
        if path is None:
            raise ValueError("mode 'save' needs a path")
        from pathlib import Path

        Path(path).parent.mkdir(parents=True, exist_ok=True)
        rec.save(str(path), default_blueprint=layout)
    elif mode == "spawn":
        rec.spawn(default_blueprint=layout)
    elif mode == "serve":
        from . import serve

        srv = server if server is not None else serve.current() or serve.start_server()
        rec.connect_grpc(srv.grpc_url, default_blueprint=layout)
    elif mode == "connect":
        if connect is None:
            raise ValueError("mode 'connect' needs a URL")
        rec.connect_grpc(connect, default_blueprint=layout)
    else:
        raise ValueError(f"viewer mode must be save, spawn, serve or connect, got {mode!r}")
    return rec


def start_server(timeout: float = 30.0):
    """Start (once per process) the loopback Rerun server on the default ports; see :mod:`.serve`."""
    from . import serve

    return serve.current() or serve.start_server(timeout=timeout)


def serve_until_interrupted(say) -> None:
    """Keep the server this process started up until Ctrl-C or SIGTERM, then stop it; see :mod:`.serve`."""
    from . import serve

    serve.serve_until_interrupted(say)
