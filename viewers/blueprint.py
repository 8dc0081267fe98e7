"""Entity paths and the default blueprint of the Rerun view (STYLE principles 7-8).

Entity paths, relative to a run's prefix (``""`` for one run, ``runs/<label>/`` when several are compared):

* ``world/...``: the table seen from above, in metres (y drawn upwards): ``subspace/<type>`` outlines,
  ``benchmark/<type>`` points and ``teachers/<name>``' demonstrated outcomes (static); ``legend``, the
  colour legend (static); ``outcomes``, one row per movement, accumulated up to the time cursor; ``goal``
  and ``demonstration`` of the current episode; ``arm`` and ``ball_path`` of the last re-executed movement.
* ``animation/...``: chosen episodes played in the movement's own time on the ``animation`` timeline
  (seconds): ``learner/{arm,ball,ball_path,release}``, ``teacher/{arm,ball,ball_path,release}`` (the
  teacher's body executing its demonstration), ``goal``, ``demonstrated``; ``animation_distance/learner``
  and ``animation_distance/teacher-<n>``: the ball's distance to the goal (m); ``animation_log``: one line
  per animated movement.
* ``shares/{strategy,kind}``: stacked bars of the share of episodes per strategy and per outcome type
  chosen, one per window of 1/40 of the budget (what Fig. 4 shows); ``shares/axes``, ``shares/labels``
  (static), ``shares/cursor`` (the time cursor, moved at each evaluation).
* ``regions/<type>/boxes``, ``regions/<type>/labels``: the region tree's leaves, normalised.
* ``log10_error/<type>``, ``log10_error/mean``: log10 of the benchmark error; ``competence/<strategy>``: the
  mean competence of the strategy's last 20 episodes; ``interest/strategy/<strategy>``: at each change of the
  strategy's largest interest over the current regions, the mean of its last 20 such values;
  ``interest/map/...``: the strategy x region heat map with the top pairs (every pair's own series is in
  the archive's ``interest`` table: ~190 of them for 10k movements, too many to read as lines).
* ``log``: splits, the run's start and end.

Timelines: ``movement`` (a sequence: movements executed so far) for everything, ``animation`` for the
chosen episodes.
"""

from __future__ import annotations

import uuid
from collections.abc import Sequence
from dataclasses import dataclass

from .palette import WHITE

TIMELINE = "movement"
ANIMATION = "animation"
APP_ID = "sgim_repro"

# ----- entity paths (relative to a run's prefix) -------------------------------------------------
WORLD = "world"
OUTCOMES = "world/outcomes"
GOAL = "world/goal"
DEMONSTRATION = "world/demonstration"
ARM = "world/arm"
BALL_PATH = "world/ball_path"
ANIM = "animation"
LEGEND = "world/legend"
ANIM_DISTANCE = "animation_distance"
ANIM_LOG = "animation_log"
SHARES = "shares"
REGIONS = "regions"
ERROR = "log10_error"
COMPETENCE = "competence"
INTEREST_BY_STRATEGY = "interest/strategy"
INTEREST_MAP = "interest/map"
LOG = "log"


@dataclass(frozen=True)
class RunView:
    """One run in a view: its label (``<algorithm>-s<seed>``), entity-path prefix, algorithm, table bounds."""

    label: str
    prefix: str = ""
    algorithm: str = ""
    #: (x min, x max, y min, y max) of the table views, display coordinates; None: rerun's own fit
    bounds: tuple[float, float, float, float] | None = None
    #: the same for the animation pane (the arm's reach)
    arm_bounds: tuple[float, float, float, float] | None = None
    #: the run's outcome types (one error plot each when runs are compared)
    kinds: tuple[str, ...] = ()

    def path(self, rel: str) -> str:
        """The absolute entity path of ``rel`` for this run."""
        return "/" + self.prefix + rel


def _rrb():
    import rerun.blueprint as rrb

    return rrb


def _whole_timeline():
    """The x axis of a time-series view: the whole recorded timeline, never a window around the cursor."""
    import rerun as rr

    rrb = _rrb()
    return rrb.TimeAxis(
        view_range=rr.TimeRange(start=rrb.TimeRangeBoundary.infinite(), end=rrb.TimeRangeBoundary.infinite()),
        link="Independent",
    )


def series_view(origin: str | None, name: str, contents=None, overrides=None, legend: str = "RightTop"):
    """A time-series view over the whole run, white background, the legend in a corner (``legend``: the top
    right by default)."""
    import rerun.blueprint.archetypes as rrba

    rrb = _rrb()
    kw = {"contents": contents} if contents is not None else {}
    return rrb.TimeSeriesView(
        origin=origin or "/",
        name=name,
        axis_x=_whole_timeline(),
        background=rrba.PlotBackground(color=WHITE, show_grid=True),
        plot_legend=rrb.PlotLegend(corner=legend, visible=True),
        overrides=overrides,
        **kw,
    )


def _spatial(origin: str, name: str, *, contents=None, overrides=None, bounds=None):
    rrb = _rrb()
    kw = {"contents": contents} if contents is not None else {}
    if bounds is not None:
        kw["visual_bounds"] = rrb.VisualBounds2D(x_range=bounds[:2], y_range=bounds[2:])
    return rrb.Spatial2DView(
        origin=origin,
        name=name,
        background=rrb.Background(kind="SolidColor", color=WHITE),
        overrides=overrides,
        **kw,
    )


def table_view(run: RunView, name: str | None = None):
    """The table from above: outcomes so far (up to the cursor), goal, demonstration, last traced arm."""
    rrb = _rrb()
    so_far = rrb.VisibleTimeRanges(
        timeline=TIMELINE, start=rrb.TimeRangeBoundary.infinite(), end=rrb.TimeRangeBoundary.cursor_relative()
    )
    return _spatial(
        run.path(WORLD),
        name or "table (m): outcomes so far by strategy, goal, arm",
        overrides={run.path(OUTCOMES): so_far},
        bounds=run.bounds,
    )


def animation_view(run: RunView, name: str | None = None):
    """Chosen episodes in motion: choose the ``animation`` timeline and scrub."""
    return _spatial(
        "/" + run.prefix.rstrip("/"),
        name or "animation (choose the timeline 'animation')",
        contents=[run.path(ANIM) + "/**", run.path(WORLD) + "/subspace/**"],
        bounds=run.arm_bounds,
    )


def shares_view(run: RunView, name: str | None = None):
    """The stacked share bars of the windows closed up to the cursor, and the cursor."""
    from .shares import CHART_WIDTH

    return _spatial(
        run.path(SHARES),
        name or "choices so far: strategy (Fig. 4a) and outcome type (Fig. 4b)",
        bounds=(-0.3, CHART_WIDTH + 0.6, -1.2, 0.47),
    )


def interest_map_view(run: RunView):
    return _spatial(run.path(INTEREST_MAP), "interest at the cursor: strategy x region")


def regions_view(run: RunView):
    return _spatial(run.path(REGIONS), "regions (normalised), coloured by best strategy")


def text_log_view(origin: str, name: str, timeline: str = TIMELINE):
    """A text log showing only its timeline's column and the text (not the entity path or the level)."""
    import rerun.blueprint.archetypes as rrba
    import rerun.blueprint.encodings as rrbe

    columns = rrba.TextLogColumns(
        timeline_columns=[rrbe.TimelineColumn(timeline)],
        text_log_columns=[
            rrbe.TextLogColumn("EntityPath", visible=False),
            rrbe.TextLogColumn("LogLevel", visible=False),
            rrbe.TextLogColumn("Body"),
        ],
    )
    return _rrb().TextLogView(origin=origin, name=name, columns=columns)


def run_layout(run: RunView):
    """The layout of one run on the ``movement`` timeline: scene and choices | curves | interest, regions, log."""
    from .shares import COMPETENCE_EPISODES, INTEREST_VALUES

    rrb = _rrb()
    return rrb.Horizontal(
        rrb.Vertical(table_view(run), shares_view(run), row_shares=[3, 2]),
        rrb.Vertical(
            series_view(run.path(ERROR), "log10 of the benchmark error (fraction of the diagonal): -2 is 0.01"),
            series_view(
                run.path(COMPETENCE), f"competence by strategy: mean of its last {COMPETENCE_EPISODES} episodes"
            ),
            series_view(
                run.path(INTEREST_BY_STRATEGY),
                f"interest by strategy: mean of its last {INTEREST_VALUES} values of the max over regions",
                legend="LeftTop",  # the means rise through the run: the top left is empty, the top right is not
            ),
        ),
        rrb.Vertical(
            interest_map_view(run),
            regions_view(run),
            text_log_view(run.path(LOG), "log"),
            row_shares=[3, 3, 1],
        ),
        column_shares=[4, 4, 3],
        name=run.label,
    )


def animation_layout(run: RunView):
    """The layout of one run on the ``animation`` timeline: the animated episodes, the ball's distance to the
    goal through each movement, and a line per animated movement (every pane has data on that timeline)."""
    rrb = _rrb()
    return rrb.Horizontal(
        animation_view(run, "animated episodes (the timeline 'animation')"),
        rrb.Vertical(
            series_view(run.path(ANIM_DISTANCE), "the ball's distance to the goal (m) through each movement"),
            text_log_view(run.path(ANIM_LOG), "animated movements", ANIMATION),
            row_shares=[3, 2],
        ),
        column_shares=[5, 4],
        name=f"{run.label}: animation",
    )


def compare_layout(runs: Sequence[RunView]):
    """Several runs: their benchmark errors (mean and per outcome type) in one plot each, one colour per run
    (its algorithm's, as in the paper's figures), their tables and choices side by side."""
    import rerun as rr

    from .palette import run_colours

    rrb = _rrb()
    colours = run_colours([r.algorithm for r in runs])
    kinds = sorted({k for r in runs for k in r.kinds})

    def overlay(rel: str, title: str):
        style = {
            r.path(rel): rr.SeriesLines(colors=[c], names=[r.label], widths=[2.5])
            for r, c in zip(runs, colours, strict=True)
        }
        return series_view(None, title, contents=[r.path(rel) for r in runs], overrides=style)

    return rrb.Vertical(
        rrb.Horizontal(
            overlay(f"{ERROR}/mean", "log10 of the benchmark error, mean over outcome types"),
            *(overlay(f"{ERROR}/{k}", f"log10 of the benchmark error, {k}") for k in kinds),
        ),
        rrb.Horizontal(*(table_view(r, f"{r.label}: table (m)") for r in runs)),
        rrb.Horizontal(*(shares_view(r, f"{r.label}: choices over time") for r in runs)),
        row_shares=[3, 3, 3],
        name="compare",
    )


def default_blueprint(runs: Sequence[RunView] | None = None, timeline: str = TIMELINE, *, animate: bool = True):
    """The layout shipped with the package: one run's layout, or for several a comparison tab first and
    one tab per run; with ``animate``, an animation tab per run after those (the panes of the ``movement``
    tabs have no data on the ``animation`` timeline, and the other way round). View and container ids are
    derived from their place in the layout, so the same runs always give the same blueprint. ``timeline``:
    the one the time panel starts on (``movement`` or ``animation``; the animation starts paused at its
    beginning), and the tab open first: the first run's animation tab for ``animation``."""
    if timeline not in (TIMELINE, ANIMATION):
        raise ValueError(f"timeline must be {TIMELINE} or {ANIMATION}, got {timeline!r}")
    rrb = _rrb()
    runs = list(runs) if runs else [RunView("run")]
    tabs = ([compare_layout(runs)] if len(runs) > 1 else []) + [run_layout(r) for r in runs]
    first_animation = len(tabs)
    if animate:
        tabs += [animation_layout(r) for r in runs]
    active = first_animation if animate and timeline == ANIMATION else 0
    root = tabs[0] if len(tabs) == 1 else rrb.Tabs(*tabs, active_tab=active)
    _stable_ids(root, "sgim-repro")
    return rrb.Blueprint(
        root,
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(timeline=timeline, state="collapsed", play_state="paused" if timeline == ANIMATION else None),
        auto_views=False,
        auto_layout=False,
    )


def _stable_ids(part, path: str) -> None:
    """Replace the random ids rerun gives views and containers by ids derived from their place."""
    part.id = uuid.uuid5(uuid.NAMESPACE_URL, path)
    if isinstance(part, _rrb().Container):
        for i, child in enumerate(part.contents):
            _stable_ids(child, f"{path}/{i}")
