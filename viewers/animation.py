"""Which episodes are animated, and where each of their movements lies on the ``animation`` timeline.

An animated episode's first :data:`ATTEMPTS` movements are re-executed with drawing data (in the
viewer's process: a few dozen movements per run) and laid out one after another on the ``animation``
timeline (seconds), each a *segment*: the learner's arm and ball in the movement's own time, beside the
teacher's body executing its demonstration when the episode asked a teacher for one. A blank
:data:`GAP` separates segments. Rerun-free: the sink turns segments into rows.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

#: movements of an animated episode that are animated (the learner's first attempts)
ATTEMPTS = 3
#: seconds of blank animation timeline between two segments
GAP = 0.5


def parse_episodes(spec: str) -> str | frozenset[int]:
    """``auto``, ``none`` or comma-separated episode numbers (``3,40,120``) as ``"auto"``, ``"none"`` or a set.

    Raises:
        ValueError: anything else, naming the bad part.
    """
    s = spec.strip().lower()
    if s in ("auto", "none"):
        return s
    out = set()
    for part in s.split(","):
        part = part.strip()
        if not part.isdigit():
            raise ValueError(f"episodes to animate must be auto, none or numbers like 3,40,120; got {part!r}")
        out.add(int(part))
    return frozenset(out)


@dataclass(frozen=True)
class Motion:
    """One movement's drawing data, in display coordinates (metres).

    Attributes:
        times: shape (n,), seconds from the movement's start, of the arm postures.
        joints: shape (n, J + 1, 2): shoulder, joints and hand at each of ``times``.
        ball: shape (m, 2): the ball's path (in the hand, then sliding to rest).
        ball_times: shape (m,), seconds.
        release: index into ``ball`` of the release (the last point in the hand).
    """

    times: np.ndarray
    joints: np.ndarray
    ball: np.ndarray
    ball_times: np.ndarray
    release: int

    @property
    def duration(self) -> float:
        """Seconds until the last posture or ball position."""
        ends = [float(a[-1]) for a in (self.times, self.ball_times) if len(a)]
        return max(ends, default=0.0)


def motion_of(trace, to_display) -> Motion:
    """A :class:`~sgim_repro.env.base.Trace` in display coordinates (``to_display``: array (k, 2) -> (k, 2))."""
    joints = np.asarray(trace.joints, dtype=np.float64)
    shape = joints.shape
    joints = to_display(joints.reshape(-1, 2)).reshape(shape)
    ball = to_display(np.asarray(trace.ball, dtype=np.float64).reshape(-1, 2))
    release = min(max(len(trace.times) - 1, 0), max(len(ball) - 1, 0))
    return Motion(np.asarray(trace.times, dtype=np.float64), joints, ball, np.asarray(trace.ball_times), release)


@dataclass(frozen=True)
class Segment:
    """One animated movement on the ``animation`` timeline."""

    start: float
    end: float
    episode: int
    movement: int
    attempt: int
    strategy: str
    caption: str
    learner: Motion
    teacher: Motion | None
    teacher_id: int | None
    goal: tuple[float, float] | None
    demonstrated: tuple[float, float] | None


@dataclass
class _Episode:
    episode: int
    strategy: str
    goal: tuple[float, float] | None
    teacher: int | None = None
    demo_policy: tuple[float, ...] | None = None
    demonstrated: tuple[float, float] | None = None
    attempts: int = 0
    teacher_motion: Motion | None = None
    teacher_tried: bool = False


class Animator:
    """Follows the event stream, says which movements to animate, and lays segments out in order.

    Args:
        episodes: ``"auto"`` (the first episode of each strategy that starts at or after half the
            movement budget, so that the attempts shown are informed ones), ``"none"``, or episode numbers.
        budget: the run's movement budget (for ``auto``).
    """

    def __init__(self, episodes: str | frozenset[int] = "auto", budget: int = 0) -> None:
        self.episodes = episodes
        self.budget = budget
        self.clock = 0.0
        self.segments: list[Segment] = []
        self._current: _Episode | None = None
        self._strategies_done: set[str] = set()

    def decision(self, episode: int, movement: int, strategy: str, goal) -> None:
        """An episode starts; decide whether it is animated."""
        self._current = None
        if self.episodes == "none":
            return
        if self.episodes == "auto":
            if movement < self.budget // 2 or strategy in self._strategies_done:
                return
            self._strategies_done.add(strategy)
        elif episode not in self.episodes:
            return
        self._current = _Episode(episode, strategy, goal)

    def demonstration(self, teacher: int, policy, outcome) -> None:
        """The current episode received a demonstration (policy in the teacher's encoding)."""
        if self._current is not None:
            self._current.teacher = teacher
            self._current.demo_policy = tuple(policy)
            self._current.demonstrated = outcome

    def wants(self) -> bool:
        """Whether the next movement is to be animated."""
        return self._current is not None and self._current.attempts < ATTEMPTS

    def teacher_request(self) -> tuple[int, tuple[float, ...]] | None:
        """(teacher, policy) of a demonstration still to be traced in the teacher's body, once per episode."""
        ep = self._current
        if ep is None or ep.demo_policy is None or ep.teacher_tried:
            return None
        ep.teacher_tried = True
        return ep.teacher, ep.demo_policy

    def teacher_motion(self, motion: Motion | None) -> None:
        """The teacher's demonstration as drawn (None: the body cannot be rebuilt)."""
        if self._current is not None:
            self._current.teacher_motion = motion

    def add(self, movement: int, motion: Motion) -> Segment:
        """Lay out the next animated movement of the current episode (call only when :meth:`wants`)."""
        ep = self._current
        assert ep is not None
        ep.attempts += 1
        teacher = ep.teacher_motion
        length = max(motion.duration, teacher.duration if teacher is not None else 0.0)
        who = f", teacher {ep.teacher}'s demonstration beside it" if ep.teacher_motion is not None else ""
        caption = f"episode {ep.episode} ({ep.strategy}), attempt {ep.attempts}: movement {movement}{who}"
        seg = Segment(
            start=self.clock,
            end=self.clock + length,
            episode=ep.episode,
            movement=movement,
            attempt=ep.attempts,
            strategy=ep.strategy,
            caption=caption,
            learner=motion,
            teacher=teacher,
            teacher_id=ep.teacher if teacher is not None else None,
            goal=ep.goal,
            demonstrated=ep.demonstrated,
        )
        self.clock = seg.end + GAP
        self.segments.append(seg)
        return seg


def teacher_body_env(env, teacher):
    """The environment in ``teacher``'s body, for environments with a dataclass ``body`` attribute built as
    ``type(env)(env.config, body)`` (the tabletop arm); None when it cannot be rebuilt."""
    body = getattr(teacher, "body", None)
    own = getattr(env, "body", None)
    if not body or own is None or not dataclasses.is_dataclass(own):
        return None
    try:
        return type(env)(env.config, dataclasses.replace(own, **body))
    except (TypeError, ValueError):
        return None
