"""The retry policy: a pure function of (what went wrong, the job) -> a decision.

No database, no clock: :mod:`service.store` applies the decision.
"""
from __future__ import annotations

import enum
from dataclasses import dataclass

from service.jobs import Job

#: seconds before a job that raised is offered again, doubled per attempt, capped
BACKOFF_BASE_S = 1.0
BACKOFF_CAP_S = 60.0


class LeaseExpired(Exception):
    """The job's worker stopped heartbeating (killed, frozen or partitioned)."""


class HandedBack(Exception):
    """The worker is shutting down and returns the job unfinished."""


class Action(str, enum.Enum):
    requeue = "requeue"
    fail = "fail"


@dataclass(frozen=True)
class Decision:
    """``delay_s``: how long a requeued job waits before it can be claimed again [s]."""

    action: Action
    reason: str
    delay_s: float = 0.0


def decide(exc: BaseException, job: Job) -> Decision:
    """Decide what happens to ``job`` after ``exc`` ended its current attempt.

    - a hand-back on shutdown is not the job's fault: requeue at once;
    - a ``ValueError`` is bad input and will fail again: fail now;
    - a lost worker or an unexpected error: requeue (errors with exponential
      backoff) until ``job.attempts`` reaches ``job.max_attempts``, then fail.
    """
    if isinstance(exc, HandedBack):
        return Decision(Action.requeue, f"handed back on attempt {job.attempts}: {exc}")
    if isinstance(exc, ValueError):
        return Decision(Action.fail, f"invalid input: {exc}")
    if isinstance(exc, LeaseExpired):
        what, delay = f"lease expired (worker lost): {exc}", 0.0
    else:
        what = f"{type(exc).__name__}: {exc}"
        delay = min(BACKOFF_BASE_S * 2 ** max(job.attempts - 1, 0), BACKOFF_CAP_S)
    if job.attempts >= job.max_attempts:
        return Decision(Action.fail, f"gave up after {job.attempts} of {job.max_attempts} attempts; last: {what}")
    return Decision(Action.requeue, f"attempt {job.attempts} of {job.max_attempts} ended: {what}", delay)
