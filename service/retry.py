"""The retry policy: a pure function of (what went wrong, the job) -> a decision.

No database, no clock: :mod:`service.store` applies the decision.
"""
from __future__ import annotations

import enum
from dataclasses import dataclass

from sqlalchemy.exc import OperationalError

from service.jobs import Job

#: failures of the machine or the database, not of the design: worth another attempt
TRANSIENT = (OperationalError, OSError, MemoryError, TimeoutError)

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
    - a lost worker (``LeaseExpired``) or a transient failure of the machine or the
      database (``TRANSIENT``): requeue (the latter with exponential backoff) until
      ``job.attempts`` reaches ``job.max_attempts``, then fail;
    - any other exception comes from the design stages, which are deterministic for a
      spec and seed: it would fail again, so fail now with the error.
    """
    if isinstance(exc, HandedBack):
        return Decision(Action.requeue, f"handed back on attempt {job.attempts}: {exc}")
    if not isinstance(exc, (LeaseExpired,) + TRANSIENT):
        return Decision(Action.fail, f"design failed: {type(exc).__name__}: {exc}")
    if isinstance(exc, LeaseExpired):
        what, delay = f"lease expired (worker lost): {exc}", 0.0
    else:
        what = f"{type(exc).__name__}: {exc}"
        delay = min(BACKOFF_BASE_S * 2 ** max(job.attempts - 1, 0), BACKOFF_CAP_S)
    if job.attempts >= job.max_attempts:
        return Decision(Action.fail, f"gave up after {job.attempts} of {job.max_attempts} attempts; last: {what}")
    return Decision(Action.requeue, f"attempt {job.attempts} of {job.max_attempts} ended: {what}", delay)
