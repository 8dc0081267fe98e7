"""A child process that re-executes movements with drawing data, so a live Rerun view costs the run
almost nothing on a machine with a second core.

Started as ``python -P -m sgim_repro.viewers.trace_worker`` (-P: never the current folder; no multiprocessing:
nothing of the parent's main module is re-imported). Protocol over stdin/stdout: length-prefixed pickles. The
first request is the environment's :func:`~sgim_repro.env.rebuild.rebuild_recipe` (its name or import path,
options, and the parent's ``sys.path`` and working folder): the child builds it with
:func:`~sgim_repro.env.rebuild.rebuild_env`, as ``env check``'s fresh-process digest does (never a pickled
environment). Every next request is ``(index, policy)``, answered by ``(index, hand_joints, ball_path)``. A
child that cannot build the environment answers ``("error", why)`` and exits; the parent then traces in its
own process. The child's own stdout is its stderr: what an environment's module prints cannot corrupt the
answers.
"""

from __future__ import annotations

import contextlib
import os
import pickle
import queue
import struct
import subprocess
import sys
import threading

import numpy as np

#: the first field of the child's answer when it cannot build the environment (then it exits)
ERROR = "error"


def _send(stream, obj) -> None:
    data = pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)
    stream.write(struct.pack("<I", len(data)) + data)


def _recv(stream):
    head = stream.read(4)
    if len(head) < 4:
        return None
    (n,) = struct.unpack("<I", head)
    return pickle.loads(stream.read(n))


def trace_of(env, policy, index: int):
    """(final arm posture (J + 1, 2), ball path (m, 2)) of one movement, or None without a trace."""
    rng = None if env.deterministic else np.random.default_rng(index)
    o = env.execute(np.asarray(policy, dtype=np.float64), rng, trace=True)
    return None if o.trace is None else (o.trace.joints[-1], o.trace.ball)


class TraceWorker:
    """Parent side: submit movements, collect their traces as they come back.

    Args:
        recipe: the environment's :func:`~sgim_repro.env.rebuild.rebuild_recipe`.
    """

    def __init__(self, recipe: dict) -> None:
        self._proc = subprocess.Popen(
            [sys.executable, "-P", "-m", "sgim_repro.viewers.trace_worker"],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            cwd=recipe["cwd"],
        )
        self.spec = recipe["spec"]
        _send(self._proc.stdin, recipe)
        self.results: queue.Queue = queue.Queue()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()
        self.submitted = 0
        self.answered = 0

    def _read(self) -> None:
        while True:
            try:
                msg = _recv(self._proc.stdout)
            except (OSError, ValueError, EOFError, pickle.UnpicklingError):
                msg = None
            self.results.put(msg)  # None: the child is gone
            if msg is None:
                break

    def collect(self, *, wait: bool, timeout: float = 120.0) -> list[tuple]:
        """The answers received so far, in arrival order; with ``wait``, block until every submitted movement
        is answered (so that what a recording holds at each flush does not depend on timing).

        Raises:
            OSError: the child stopped (or, with ``wait``, did not answer within ``timeout`` seconds).
        """
        out = []
        if wait and self.answered < self.submitted:
            self._proc.stdin.flush()
        while self.answered < self.submitted or not wait:
            try:
                msg = self.results.get(timeout=timeout) if wait else self.results.get_nowait()
            except queue.Empty:
                if not wait:
                    break
                raise OSError(f"the trace worker did not answer within {timeout:.0f} s") from None
            if msg is None or msg[0] == ERROR:
                self.results.put(msg)  # stays visible to the next call
                raise OSError("the trace worker stopped" + (f": {msg[1]}" if msg else ""))
            self.answered += 1
            out.append(msg)
        return out

    #: requests written to the pipe together (one system call each batch, not each movement)
    BATCH = 16

    def submit(self, index: int, policy) -> None:
        """Ask for the trace of movement ``index`` (sent with the next batch, or by :meth:`collect`)."""
        _send(self._proc.stdin, (index, tuple(policy)))
        self.submitted += 1
        if self.submitted % self.BATCH == 0:
            self._proc.stdin.flush()

    def close(self) -> None:
        """No more requests; wait for the child to answer the pending ones and exit."""
        with contextlib.suppress(OSError):  # the child is gone: nothing more will come back
            self._proc.stdin.close()
        self._reader.join(timeout=600)
        self._proc.stdout.close()
        try:
            self._proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            self._proc.kill()
            self._proc.wait()


def main() -> None:
    """Child side."""
    inp = sys.stdin.buffer
    out = os.fdopen(os.dup(sys.stdout.fileno()), "wb")  # the answers' own pipe ...
    sys.stdout.flush()
    os.dup2(sys.stderr.fileno(), sys.stdout.fileno())  # ... and whatever else is printed goes to stderr
    first = _recv(inp)
    if first is None:  # the parent went away before asking anything
        return
    from sgim_repro.env.rebuild import rebuild_env

    try:
        env = rebuild_env(first)
    except Exception as exc:  # noqa: BLE001 - user code: whatever stops the rebuild is named, not a traceback
        _send(out, (ERROR, f"environment {first.get('spec')!r} cannot be rebuilt in the worker: {exc}"))
        out.flush()
        return
    while (req := _recv(inp)) is not None:
        index, policy = req
        tr = trace_of(env, policy, index)
        _send(out, (index, *(tr if tr is not None else (None, None))))
        out.flush()


if __name__ == "__main__":
    main()
