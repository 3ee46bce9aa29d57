"""The designs of one DoF checked on an executor and taken in the order of submission.

:class:`CheckQueue` is how :func:`engine.design_search.search_dof` checks its designs: each
is submitted as it is generated (inline, or as a work item on a pool of worker
processes, :mod:`engine.parallel`), up to one per worker ahead of the generator, and the
checks are applied in submission order, so the designs checked, the counts that bound
them and the design accepted are the same on any number of workers.
"""
from __future__ import annotations

import time
from collections import deque
from concurrent.futures import Executor, Future, wait
from typing import Callable, Optional

from modsynth.engine import margins, parallel, timings
from modsynth.engine.candidates import rejected_line
from modsynth.engine.task import Task
from modsynth.engine.timings import stage

Progress = Callable[[float, str], None]


class Settled(Exception):
    """Raised by :meth:`CheckQueue.poll` inside a design source: the checks taken settled
    the DoF (or spent its counts, or met the deadline), so the source can stop."""


def check_item(check: Callable, syn: dict, deadline: float) -> tuple[object, dict]:
    """A work item in a worker process: ``check(task, syn, deadline, progress)``
    (:func:`engine.design_search.check_design`) on the inherited task, with its stage seconds."""
    task = parallel.inherited("task")
    with timings.clock() as c:
        cand = check(task, syn, deadline, lambda f, msg: None)
    return cand, c.seconds


class CheckQueue:
    """The designs of one DoF checked on an executor, taken in submission order.

    ``submit`` returns what the design generators need to know, as of the checks taken so
    far: True when a design does the job with the margins (:mod:`engine.margins`), None
    when the counts are spent or the deadline passed (the rest are cancelled), False to
    go on."""

    def __init__(self, task: Task, n: int, deadline: float, progress: Progress, out,
                 executor: Executor, check: Callable) -> None:
        """out : the DoF's :class:`engine.design_search.DofOutcome`; check : its ``check_design``."""
        self.task, self.n, self.deadline, self.progress, self.out = task, n, deadline, progress, out
        self.check = check
        self.executor, self.inline = executor, parallel.is_inline(executor)
        self.window = parallel.width(executor)
        self.pending: deque = deque()  # (future, source, start, progress fraction, number)
        self.submitted, self.last_start, self.stopped = 0, -1, False

    def submit(self, syn: dict, source: str, start: int, frac: float) -> Optional[bool]:
        if self.stopped:
            return True if self.out.settled else None
        self.submitted += 1
        k = self.submitted
        if self.inline:  # in this process: its progress (and so cancellation) inside the check
            c = self.check(self.task, syn, self.deadline,
                             lambda f, msg: self.progress(frac, f"dof {self.n}, design {k}: {msg}"))
            fut: Future = Future()
            fut.set_result((c, {}))
        else:
            fut = self.executor.submit(check_item, self.check, syn, self.deadline)
        self.pending.append((fut, source, start, frac, k))
        return self.settle(block=len(self.pending) >= self.window)

    def poll(self) -> None:
        """Take the checks that have ended, between a source's steps (its progress reports):
        raise :class:`Settled` when they settle the DoF.  Without it, a design found early
        in a long source (the twist tuples: one design at tuple 384 of 12288) waited for the
        source's next design, or its end, to be taken (5dof_6poses seed 1: 7 s).  The checks
        are still taken in submission order, so the design accepted does not change."""
        if self.pending and self.settle(block=False) is not False:  # inline, none is pending: each was taken at its submit
            raise Settled

    def drain(self) -> Optional[bool]:
        verdict: Optional[bool] = False
        while self.pending and verdict is False:
            verdict = self.settle(block=True)
        return verdict

    def settle(self, block: bool) -> Optional[bool]:
        """Take the finished checks at the head of the queue (waiting for the head when
        ``block``) and apply them in order (module doc)."""
        out = self.out
        while self.pending and (block or self.pending[0][0].done()):
            fut, source, start, frac, k = self.pending.popleft()
            with stage("check_wait"):
                while not fut.done():
                    wait([fut], timeout=0.5)
                    self.progress(frac, f"dof {self.n}: checking design {k}")
            c, seconds = fut.result()
            cur = timings.current()
            if cur is not None:
                cur.add_workers(seconds)
            c.source = source
            c.margins_ok = margins.judge(self.task, c)
            out.candidates.append(c)
            self.last_start = start
            self.progress(frac, f"dof {self.n}, " + (
                rejected_line(k, c) if not c.ok else f"design {k}: does the job" if c.margins_ok
                else f"design {k}: does the job without the margins; searching on"))
            if out.settled or out.spent or time.monotonic() > self.deadline:
                self.stopped = True
                for f, *_ in self.pending:
                    f.cancel()
                self.pending.clear()
                return True if out.settled else None
            block = False
        return False


def forward_only(progress: Progress) -> Progress:
    """``progress`` that never reports less than it has reported (a check taken from the
    queue reports the fraction its design was generated at, behind the generator's)."""
    high = [0.0]

    def report(f: float, msg: str) -> None:
        high[0] = max(high[0], f)
        progress(high[0], msg)
    return report
