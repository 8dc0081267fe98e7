"""A person as a teacher: the learner's requests handed to a page, the person's answers handed back.

The learner runs in one thread, the web server (:mod:`sgim_repro.teach.server`) in another; a :class:`Bridge`
joins them. When the learner asks the person (:class:`PersonTeacher`, through ``_Run.ask``), its thread waits
in :meth:`Bridge.ask` while the page shows the request; the person previews movements (each executed in the
learner's own physics, without noise, outside the run: :meth:`Bridge.preview`) and then submits one or skips
(:meth:`Bridge.answer`). What happens while a request is pending (docs/teach.md):

* the learner **waits**: a person's answer is the point of asking;
* after ``answer_timeout`` seconds without an answer, the request ends as ``"no answer"``; a skip ends it as
  ``"skip"``. Either way the episode goes on without a demonstration: the strategy that asked explores
  autonomously towards its goal (:mod:`sgim_repro.learner.strategies`), and its competence is credited to it, so
  a teacher who does not answer earns the strategy little progress;
* a page that was open and stops polling for ``page_timeout`` seconds while a request is pending stops the run
  (:class:`TeachingStopped`): its archive is a flagged prefix, like any run killed midway.

Every request, preview and answer (with its response time) becomes an event of the record (``teach_request``,
``teach_preview``, ``teach_answer``, and a ``demonstration`` for an answer that is one): ``verify`` replays the
run from those events with :class:`RecordedPerson`, with no person, to the same bytes. Nothing the page sends
is executed: a policy is a list of numbers, checked (:func:`~sgim_repro.env.base.check_policy`) before use.
"""

from __future__ import annotations

import dataclasses
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..env.base import PolicyError, check_policy

#: The answers a request can end with.
ANSWERS = ("demonstration", "skip", "no answer")


class TeachError(ValueError):
    """Something the page sent that cannot be taken (a bad policy, an answer to a request not pending): one line."""


class TeachingStopped(RuntimeError):
    """The page went away (or the server stopped) with a request pending: the run stops there."""


class NoRecordedAnswer(RuntimeError):
    """A replay asked the person more often than the record answered (the record ends with a pending request)."""


@dataclass(frozen=True)
class PersonRequest:
    """What the learner asks the person (one ``teach_request`` event).

    Attributes:
        request_id: 0-based number of the request among the run's requests to the person.
        episode, movements_before: when it is asked.
        teacher: the person's teacher number in the world.
        request: ``"mimicry"`` (a movement towards ``goal``), ``"emulation"`` (an outcome of type ``kind``)
            or ``"teacher"`` (anything the person likes to show).
        kind: the outcome type of ``goal``.
        goal: the learner's goal, in ``kind``'s units.
    """

    request_id: int
    episode: int
    movements_before: int
    teacher: int
    request: str
    kind: str
    goal: tuple[float, ...]

    def words(self) -> str:
        """The request as the page says it."""
        if self.request == "mimicry":
            return f"Show me a movement that sends the ball to the goal (a {self.kind})."
        if self.request == "emulation":
            return f"Show me a {self.kind}: wherever you like."
        return "Show me a movement of your choice."


@dataclass(frozen=True)
class Preview:
    """A movement the person tried before answering (one ``teach_preview`` event)."""

    policy: tuple[float, ...]
    kind: str
    value: tuple[float, ...]
    seconds: float  # since the request was asked


@dataclass(frozen=True)
class PersonAnswer:
    """How a request ended (one ``teach_answer`` event, after its previews).

    Attributes:
        answer: one of :data:`ANSWERS`.
        policy, kind, outcome: the demonstration (empty for a skip or no answer); ``outcome`` is what the
            policy reached in the learner's physics, without noise.
        response_time: seconds from the request to its end (``answer_timeout`` for no answer).
        previews: the movements tried first, in order.
    """

    answer: str
    policy: tuple[float, ...] = ()
    kind: str = ""
    outcome: tuple[float, ...] = ()
    response_time: float = 0.0
    previews: tuple[Preview, ...] = ()


def _seconds(x: float) -> float:
    return round(float(x), 3)  # milliseconds: what a page can measure, and a short record


@dataclass
class _Pending:
    req: PersonRequest
    asked: float
    previews: list[Preview] = field(default_factory=list)
    answer: PersonAnswer | None = None


class Bridge:
    """The learner's requests to a person and their answers, between two threads.

    Args:
        env: the learner's environment (previews and demonstrations are executed in it, without noise).
        answer_timeout: seconds a request waits for an answer before it ends as ``"no answer"``.
        page_timeout: seconds without a poll from a page that was open, while a request is pending, after which
            the page counts as closed (:class:`TeachingStopped`).
        clock: seconds, monotonic (tests pass their own).
        interrupt: called about five times a second while a request waits (the command line's signal check: it
            raises to stop the run).
    """

    def __init__(
        self,
        env: Any,
        *,
        answer_timeout: float = 300.0,
        page_timeout: float = 15.0,
        clock: Callable[[], float] = time.monotonic,
        keep_outcomes: int = 5000,
        interrupt: Callable[[], None] | None = None,
    ) -> None:
        self.env = env
        self.answer_timeout = answer_timeout
        self.page_timeout = page_timeout
        self.clock = clock
        self._cv = threading.Condition()
        self._pending: _Pending | None = None
        self._seen: float | None = None  # last poll of a page
        self._status = "running"
        self._outcomes: list[tuple[str, tuple[float, ...]]] = []  # the learner's movements' outcomes (for drawing)
        self._keep = keep_outcomes
        self._movements = 0
        self._log: list[dict] = []  # the requests so far and how they ended (for the page)
        self._stop = False
        self._interrupt = interrupt

    # ----- the learner's side ---------------------------------------------------------------------------------
    def ask(self, req: PersonRequest) -> PersonAnswer:
        """Show ``req`` and wait for its answer (see the module docstring for how long).

        Raises:
            TeachingStopped: the page was closed, or :meth:`stop` was called, with ``req`` pending.
        """
        with self._cv:
            p = self._pending = _Pending(req, self.clock())
            self._cv.notify_all()
            while p.answer is None:
                if self._interrupt is not None:
                    try:
                        self._interrupt()
                    except BaseException:
                        self._pending = None
                        raise
                now = self.clock()
                if self._stop:
                    self._pending = None
                    raise TeachingStopped("the teaching server stopped with a request pending")
                if self._seen is not None and now - max(self._seen, p.asked) > self.page_timeout:
                    self._pending = None
                    raise TeachingStopped(
                        f"the teaching page was closed (no poll for {self.page_timeout:g} s) with request "
                        f"{req.request_id} pending"
                    )
                if now - p.asked >= self.answer_timeout:
                    p.answer = PersonAnswer("no answer", response_time=_seconds(self.answer_timeout))
                    break
                self._cv.wait(timeout=0.2)
            answer = dataclasses.replace(p.answer, previews=tuple(p.previews))
            self._log.append({"request_id": req.request_id, "request": req.request, "answer": answer.answer})
            self._pending = None
            self._cv.notify_all()
            return answer

    def emit(self, event: Any) -> None:
        """A sink: keeps the learner's outcomes so far, for the page's drawing."""
        if getattr(event, "TOPIC", "") == "movement":
            with self._cv:
                self._movements = event.index + 1
                self._outcomes.append((event.kind, tuple(event.value)))
                if len(self._outcomes) > self._keep:
                    del self._outcomes[: len(self._outcomes) - self._keep]

    def close(self) -> None:
        """A sink's close: the run is over."""
        self.finish("finished")

    def finish(self, status: str) -> None:
        """The run ended (``finished``, ``stopped`` ...): the page says so."""
        with self._cv:
            self._status = status
            self._cv.notify_all()

    def told_page(self, timeout: float = 2.0) -> bool:
        """Wait (at most ``timeout`` seconds) until a page that was open has polled since the run's status last
        changed, so that it shows how the run ended before the server goes; True if it has (or none was open)."""
        with self._cv:
            since = self.clock()
            if self._seen is None:
                return True
            return self._cv.wait_for(lambda: self._seen is not None and self._seen >= since, timeout=timeout)

    def stop(self) -> None:
        """Stop waiting: a pending or later request raises :class:`TeachingStopped` (the server is going down)."""
        with self._cv:
            self._stop = True
            self._cv.notify_all()

    # ----- the page's side ------------------------------------------------------------------------------------
    def state(self, since: int = 0) -> dict:
        """What the page shows, as JSON-able data; counts as the page's poll. ``since``: the number of outcomes
        the page already has (only the newer ones are sent)."""
        with self._cv:
            self._seen = self.clock()
            self._cv.notify_all()
            p = self._pending
            pending = None
            if p is not None and p.answer is None:
                pending = {
                    "request_id": p.req.request_id,
                    "request": p.req.request,
                    "kind": p.req.kind,
                    "goal": list(p.req.goal),
                    "teacher": p.req.teacher,
                    "episode": p.req.episode,
                    "movements_before": p.req.movements_before,
                    "words": p.req.words(),
                    "waiting": _seconds(self.clock() - p.asked),
                    "timeout": self.answer_timeout,
                    "previews": len(p.previews),
                }
            first = max(0, min(int(since), self._movements) - (self._movements - len(self._outcomes)))
            return {
                "status": self._status,
                "movements": self._movements,
                "pending": pending,
                "outcomes": [[k, list(v)] for k, v in self._outcomes[first:]],
                "outcomes_from": self._movements - len(self._outcomes) + first,
                "requests": list(self._log),
            }

    def _current(self, request_id: Any) -> _Pending:
        p = self._pending
        if p is None or p.answer is not None:
            raise TeachError("no request is pending")
        if not isinstance(request_id, int) or isinstance(request_id, bool) or request_id != p.req.request_id:
            raise TeachError(f"request {request_id!r} is not the pending one ({p.req.request_id})")
        return p

    def _execute(self, policy: Any) -> tuple[tuple[float, ...], Any]:
        try:
            pol = check_policy(policy, self.env.policy_dim)
        except PolicyError as exc:
            raise TeachError(str(exc)) from None
        return pol, self.env.execute(np.asarray(pol, dtype=np.float64), None, trace=True)

    def preview(self, request_id: Any, policy: Any) -> dict:
        """Execute ``policy`` for the pending request ``request_id`` (recorded as a preview); its outcome and
        its trace for the animation.

        Raises:
            TeachError: no such pending request, or a policy that is not ``policy_dim`` finite numbers in [-1, 1].
        """
        with self._cv:
            p = self._current(request_id)
            pol, o = self._execute(policy)
            p.previews.append(Preview(pol, o.kind, tuple(float(x) for x in o.value), _seconds(self.clock() - p.asked)))
            return {"kind": o.kind, "value": list(o.value), "trace": trace_json(o.trace)}

    def answer(self, request_id: Any, policy: Any | None) -> dict:
        """End the pending request ``request_id``: with ``policy`` as the demonstration, or skipped (None).

        Raises:
            TeachError: no such pending request, or a bad policy (nothing is recorded then).
        """
        with self._cv:
            p = self._current(request_id)
            took = _seconds(self.clock() - p.asked)
            if policy is None:
                p.answer = PersonAnswer("skip", response_time=took)
            else:
                pol, o = self._execute(policy)
                p.answer = PersonAnswer(
                    "demonstration", pol, o.kind, tuple(float(x) for x in o.value), response_time=took
                )
            self._cv.notify_all()
            return {"answer": p.answer.answer, "kind": p.answer.kind, "outcome": list(p.answer.outcome)}


def trace_json(trace: Any) -> dict | None:
    """A movement's :class:`~sgim_repro.env.base.Trace` as lists (for the page's animation), or None."""
    if trace is None:
        return None
    return {
        "times": np.asarray(trace.times).round(4).tolist(),
        "joints": np.asarray(trace.joints).round(4).tolist(),
        "ball": np.asarray(trace.ball).round(4).tolist(),
        "ball_times": np.asarray(trace.ball_times).round(4).tolist(),
    }


@dataclass(frozen=True)
class PersonTeacher:
    """The person, as a teacher of the world (the :class:`~sgim_repro.env.base.Teacher` protocol's ``name``; its
    requests go through ``ask``, which ``_Run.ask`` calls instead of ``answer``)."""

    bridge: Any  # a Bridge, or anything with ask(PersonRequest) -> PersonAnswer (RecordedPerson)
    name: str = "person"
    person: bool = True

    def ask(self, req: PersonRequest) -> PersonAnswer:
        return self.bridge.ask(req)

    def answer(self, request: Any, rng: np.random.Generator) -> Any:
        raise TeachError("a person answers through ask(), not answer()")


class RecordedPerson:
    """The person of a taught run, replayed from its record: each request gets the answer recorded for it.

    Args:
        requests: the record's ``teach_request`` events, in order.
        answers: its ``teach_answer`` events, in order (one fewer than the requests if the run stopped with one
            pending).
        previews: its ``teach_preview`` events, in order.
        env: the learner's environment: each preview's and demonstration's outcome is then executed again from its
            policy (without noise, as the page's server did) instead of read from the record, so that a replay
            checks the physics too (a record whose outcomes its policies do not reach replays differently).

    Raises (from :meth:`ask`):
        TeachError: the replay asks something else than the record's request of that number.
        NoRecordedAnswer: the record has no answer for the request (it ended with it pending).
    """

    def __init__(
        self, requests: Sequence[Any], answers: Sequence[Any], previews: Sequence[Any], env: Any | None = None
    ) -> None:
        self.requests = list(requests)
        self.answers = list(answers)
        self.env = env
        self.previews: dict[int, list[Any]] = {}
        for e in previews:
            self.previews.setdefault(e.request_id, []).append(e)

    def _outcome(self, policy: tuple[float, ...], kind: str, value: tuple[float, ...]) -> tuple[str, tuple[float, ...]]:
        if self.env is None or not policy:
            return kind, value
        o = self.env.execute(np.asarray(policy, dtype=np.float64), None)
        return o.kind, tuple(float(x) for x in o.value)

    def ask(self, req: PersonRequest) -> PersonAnswer:
        i = req.request_id
        if i < len(self.requests):
            r = self.requests[i]
            want = (r.request_id, r.episode, r.movements_before, r.teacher, r.request, r.kind, tuple(r.goal))
            got = (req.request_id, req.episode, req.movements_before, req.teacher, req.request, req.kind, req.goal)
            if want != got:
                raise TeachError(f"the replay's request {i} is {got}, the record's {want}")
        if i >= len(self.answers):
            raise NoRecordedAnswer(f"the record ends with request {i} pending")
        a = self.answers[i]
        previews = tuple(
            Preview(tuple(e.policy), *self._outcome(tuple(e.policy), e.kind, tuple(e.value)), e.seconds)
            for e in self.previews.get(i, ())
        )
        kind, outcome = self._outcome(tuple(a.policy), a.kind, tuple(a.outcome))
        return PersonAnswer(a.answer, tuple(a.policy), kind, outcome, a.response_time, previews)


def teacher_from_answers(answers: Sequence[Any], name: str = "person") -> Any:
    """A teaching session's demonstrations as a teacher set for later runs: a
    :class:`~sgim_repro.env.teachers.SetTeacher` whose demonstrations are the ``teach_answer`` events (of a taught
    run's record: ``read_archive(path).decoded("teach_answer")``) that are demonstrations, in order. An
    import-path world's factory can offer it as one of its ``teachers`` (docs/teach.md).

    Raises:
        TeachError: no answer is a demonstration.
    """
    from collections import Counter

    from ..env.teachers import Demo, SetTeacher

    demos = tuple(
        Demo(i, tuple(a.policy), a.kind, tuple(a.outcome))
        for i, a in enumerate(a for a in answers if a.answer == "demonstration")
    )
    if not demos:
        raise TeachError("the session has no demonstration to make a teacher of")
    expert = Counter(d.kind for d in demos).most_common(1)[0][0]
    return SetTeacher(name, expert, {"person": name, "demonstrations": len(demos)}, demos)
