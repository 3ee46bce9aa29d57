"""The retry policy: a pure function of (what went wrong, the job) -> a decision.

No database, no clock: :mod:`service.store` applies the decision.
"""
from __future__ import annotations

import enum
from dataclasses import dataclass

from sqlalchemy.exc import OperationalError

from modsynth.service.jobs import Job

#: failures of the machine or the database, not of the design: worth another attempt
TRANSIENT = (OperationalError, OSError, MemoryError, TimeoutError)

#: seconds before a job that raised is offered again, doubled per attempt, capped
BACKOFF_BASE_S = 1.0
BACKOFF_CAP_S = 60.0


class LeaseExpired(Exception):
    """The job's worker stopped heartbeating (killed, frozen or partitioned)."""


class HandedBack(Exception):
    """The worker is shutting down and returns the job unfinished."""


class AttemptCrashed(Exception):
    """The attempt's engine process died without an answer (a signal, or an exit code).

    ``how``: ``"SIGSEGV"`` or ``"exit code 3"``: the same ``how`` twice in a row on one job is
    a deterministic crash of the engine on that spec."""

    def __init__(self, how: str):
        super().__init__(f"the engine crashed ({how})")
        self.how = how


class AttemptOutOfMemory(Exception):
    """The attempt's engine process needed more than its memory limit (deterministic)."""


class AttemptTimedOut(Exception):
    """The attempt's engine process ran past its hard wall-clock limit (the spec's
    ``time_limit_s`` plus ``MODSYNTH_ATTEMPT_GRACE_S``) and was killed (deterministic
    enough: the same spec would run as long again)."""


class AttemptRaised(Exception):
    """An exception raised in the attempt's engine process, by its class name;
    ``transient``: it is one of :data:`TRANSIENT` (the machine's or the database's)."""

    def __init__(self, name: str, message: str, transient: bool):
        super().__init__(f"{name}: {message}")
        self.name, self.transient = name, transient


class Action(str, enum.Enum):
    requeue = "requeue"
    fail = "fail"
    cancel = "cancel"  # the user asked to cancel while it ran: it ends cancelled, not re-queued (never decide()'s)


@dataclass(frozen=True)
class Decision:
    """``delay_s``: how long a requeued job waits before it can be claimed again [s];
    ``refund``: the attempt does not count (a hand-back on shutdown)."""

    action: Action
    reason: str
    delay_s: float = 0.0
    refund: bool = False


def decide(exc: BaseException, job: Job) -> Decision:
    """Decide what happens to ``job`` after ``exc`` ended its current attempt.

    - a hand-back on shutdown is not the job's fault: requeue at once;
    - a lost worker (``LeaseExpired``) or a transient failure of the machine or the
      database (``TRANSIENT``): requeue (the latter with exponential backoff) until
      ``job.attempts`` reaches ``job.max_attempts``, then fail;
    - an engine crash is retried like a transient failure, unless the previous attempt
      crashed the same way (then it fails: deterministic); running out of the attempt's
      memory limit or its hard wall-clock limit fails at once (the same spec needs the
      same memory and time);
    - any other exception comes from the design stages, which are deterministic for a
      spec and seed: it would fail again, so fail now with the error.
    """
    if isinstance(exc, HandedBack):  # the store does not count this attempt
        return Decision(Action.requeue, f"handed back on shutdown: {exc}", refund=True)
    if isinstance(exc, (AttemptOutOfMemory, AttemptTimedOut)):
        return Decision(Action.fail, f"design failed: {exc}")
    if isinstance(exc, AttemptCrashed) and exc.args[0] in (job.error or ""):
        return Decision(Action.fail, f"design failed: {exc} on attempt {job.attempts}, as on the attempt "
                                     "before: a deterministic crash of the engine on this spec, not retried")
    transient = isinstance(exc, (LeaseExpired, AttemptCrashed) + TRANSIENT) or \
        (isinstance(exc, AttemptRaised) and exc.transient)
    if not transient:  # the exception text is internal: it stays in the worker's log
        name = exc.name if isinstance(exc, AttemptRaised) else type(exc).__name__
        return Decision(Action.fail, f"design failed: {name} (an internal error of the engine; "
                                     "the worker log has the details)")
    if isinstance(exc, LeaseExpired):
        what, delay = f"lease expired (worker lost): {exc}", 0.0
    else:
        what = f"{type(exc).__name__}: {exc}"
        delay = min(BACKOFF_BASE_S * 2 ** max(job.attempts - 1, 0), BACKOFF_CAP_S)
    if job.attempts >= job.max_attempts:
        return Decision(Action.fail, f"gave up after {job.attempts} of {job.max_attempts} attempts; last: {what}")
    return Decision(Action.requeue, f"attempt {job.attempts} of {job.max_attempts} ended: {what}", delay)
