"""The retry policy is a pure function: (exception, job) -> decision."""
from __future__ import annotations

from dataclasses import replace

import pytest

from modsynth.service.jobs import Job, JobStatus
from modsynth.service.retry import BACKOFF_CAP_S, Action, HandedBack, LeaseExpired, decide

JOB = Job(id="j", design_id="d", status=JobStatus.running, stage="synthesis", progress=0.1,
          attempts=1, max_attempts=3, error=None, created_at=0.0, started_at=1.0, finished_at=None,
          not_before=0.0, lease_token="t", lease_expires_at=2.0, worker_id="w", cancel_requested=False)


@pytest.mark.parametrize("attempts", [1, 2])
def test_lost_worker_is_requeued_at_once_below_the_limit(attempts: int) -> None:
    d = decide(LeaseExpired("no heartbeat"), replace(JOB, attempts=attempts))
    assert d.action is Action.requeue and d.delay_s == 0.0
    assert f"attempt {attempts} of 3" in d.reason and "lease expired" in d.reason


def test_lost_worker_at_the_limit_fails_with_the_reason() -> None:
    d = decide(LeaseExpired("no heartbeat"), replace(JOB, attempts=3))
    assert d.action is Action.fail
    assert "gave up after 3 of 3 attempts" in d.reason and "no heartbeat" in d.reason


def test_errors_back_off_exponentially_with_a_cap() -> None:
    delays = [decide(OSError("disk I/O error"), replace(JOB, attempts=a, max_attempts=100)).delay_s
              for a in (1, 2, 3, 4, 20)]
    assert delays == [1.0, 2.0, 4.0, 8.0, BACKOFF_CAP_S]
    assert "OSError: disk I/O error" in decide(OSError("disk I/O error"), JOB).reason


@pytest.mark.parametrize("exc", [ValueError("catalog: bad"), IndexError("list index out of range"),
                                 RuntimeError("boom")])
def test_design_errors_fail_immediately(exc) -> None:
    """The stages are deterministic for a spec and seed: a rerun would fail the same way."""
    d = decide(exc, JOB)
    assert d.action is Action.fail and f"design failed: {type(exc).__name__}" in d.reason


def test_database_errors_are_retried() -> None:
    from sqlalchemy.exc import OperationalError

    d = decide(OperationalError("SELECT 1", {}, Exception("database is locked")), JOB)
    assert d.action is Action.requeue and d.delay_s > 0


def test_hand_back_is_requeued_even_at_the_limit() -> None:
    d = decide(HandedBack("SIGTERM"), replace(JOB, attempts=3))
    assert d.action is Action.requeue and d.delay_s == 0.0


def test_job_from_row_round_trip() -> None:
    row = {f: getattr(JOB, f) for f in JOB.__dataclass_fields__}
    row.update(status="running", cancel_requested=0)
    assert Job.from_row(row) == JOB
    assert JobStatus.succeeded.terminal and not JobStatus.queued.terminal

