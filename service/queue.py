"""The worker's side of the store: claim a job under a lease, heartbeat, finish, hand back
or fail it (the retry policy of :mod:`service.retry`), reap expired leases; and the audit log.

Every write a worker makes is fenced by the attempt's ``lease_token``: once a lease has
expired and the job was re-queued (or re-claimed), the old holder's writes match no row
and are rejected.  On PostgreSQL, claims lock the candidate row ``FOR UPDATE SKIP LOCKED``
so concurrent workers never wait on each other.  :class:`JobQueue` is a mixin of
:class:`service.store.Store`, whose connection helpers it uses.
"""
from __future__ import annotations

import time
import uuid
from typing import Any, Optional

from sqlalchemy import Connection, case, insert, select, text, update

from modsynth.service.jobs import Job, JobStatus
from modsynth.service.records import Beat
from modsynth.service.retry import Action, Decision, LeaseExpired, decide
from modsynth.service.tables import artifacts, designs, events, jobs, plans


def host_clock() -> float:
    """This host's clock [s since the epoch]: the queue's clock on SQLite."""
    return time.time()


class JobQueue:
    """The queue operations of :class:`service.store.Store` (a mixin: it needs ``_writing``,
    ``engine`` and ``_write`` of the store)."""


    def claim(self, worker_id: str, lease_s: float) -> Optional[Job]:
        """Reap expired leases, then take the oldest claimable queued job with a new lease."""
        if not self._work_due():  # idle polls read only; no write lock taken
            return None
        with self._writing() as c:
            now = self._now(c)
            self._reap(c, now)
            row = c.execute(
                select(jobs).where(jobs.c.status == JobStatus.queued.value, jobs.c.not_before <= now)
                .order_by(jobs.c.created_at, jobs.c.id).limit(1).with_for_update(skip_locked=True)
            ).mappings().first()
            if row is None:
                return None
            token = uuid.uuid4().hex
            c.execute(update(jobs).where(jobs.c.id == row["id"]).values(
                status=JobStatus.running.value, attempts=jobs.c.attempts + 1, lease_token=token,
                lease_expires_at=now + lease_s, worker_id=worker_id, started_at=now,
                stage=None, progress=0.0, message=None, eta_s=None))
            job = Job.from_row(c.execute(select(jobs).where(jobs.c.id == row["id"])).mappings().one())
            self._event(c, job.id, job.attempts, "claimed", worker_id, None, now)
        return job

    def reap_expired(self) -> int:
        """Re-queue (or fail) the running jobs whose lease expired; how many.  ``serve``
        calls it, so a lost worker's job is noticed even while no worker is alive."""
        with self.engine.connect() as c:
            now = self._now(c)
            if c.execute(select(jobs.c.id).where(jobs.c.status == JobStatus.running.value,
                                                 jobs.c.lease_expires_at < now).limit(1)).first() is None:
                return 0  # the common case reads only: no write lock taken
        with self._writing() as c:
            return self._reap(c, self._now(c))

    def _work_due(self) -> bool:
        with self.engine.connect() as c:
            now = self._now(c)
            claimable = (jobs.c.status == JobStatus.queued.value) & (jobs.c.not_before <= now)
            expired = (jobs.c.status == JobStatus.running.value) & (jobs.c.lease_expires_at < now)
            return c.execute(select(jobs.c.id).where(claimable | expired).limit(1)).first() is not None

    @staticmethod
    def _now(c: Connection) -> float:
        """The queue's clock [s since the epoch]: the database server's on PostgreSQL, so
        that leases written by workers on several hosts compare on one clock (no skew
        between hosts); this host's on SQLite (one machine)."""
        if c.dialect.name == "postgresql":
            return float(c.execute(text("SELECT EXTRACT(EPOCH FROM clock_timestamp())")).scalar())
        return host_clock()

    def _reap(self, c: Connection, now: float) -> int:
        expired = c.execute(
            select(jobs).where(jobs.c.status == JobStatus.running.value, jobs.c.lease_expires_at < now)
            .with_for_update(skip_locked=True)).mappings().all()
        for row in expired:
            job = Job.from_row(row)
            if job.cancel_requested:
                self._fenced(c, job, now, "cancelled", status=JobStatus.cancelled.value,
                             finished_at=now, error="cancelled (its worker was lost)")
                continue
            lost = LeaseExpired(f"worker {job.worker_id} last renewed its lease at "
                                f"{job.lease_expires_at:.3f}, now {now:.3f}")
            self._apply(c, job, decide(lost, job), now)
        return len(expired)

    def heartbeat(self, job: Job, stage: Optional[str], progress: float, lease_s: float,
                  message: Optional[str] = None, eta_s: Optional[float] = None) -> Beat:
        """Renew the lease and record stage/progress/message/ETA; ``held=False`` if the lease
        was lost.  The stored progress of an attempt never goes back."""
        with self._writing() as c:
            now = self._now(c)
            flag = c.execute(
                update(jobs).where(jobs.c.id == job.id, jobs.c.lease_token == job.lease_token,
                                   jobs.c.status == JobStatus.running.value)
                .values(lease_expires_at=now + lease_s, stage=stage, message=message, eta_s=eta_s,
                        progress=case((jobs.c.progress > progress, jobs.c.progress), else_=progress))
                .returning(jobs.c.cancel_requested)).scalar()
            if flag is None:
                self._event(c, job.id, job.attempts, "stale_heartbeat_rejected", job.worker_id, None, now)
        return Beat(held=flag is not None, cancel_requested=bool(flag))

    def finish(self, job: Job, result: dict, files: dict[str, str], stage: Optional[str] = None,
               message: Optional[str] = None) -> Optional[str]:
        """Store the result and artifacts of the attempt holding the lease.

        Returns the status recorded: the result's, or ``"cancelled"`` when the user asked to
        cancel while the attempt ran and the attempt finished before its worker saw the
        request (a cancelled job never shows a result); None if the lease was lost (stale).
        stage, message : the last stage that ran and the outcome's summary (kept as they
        are when None); progress ends at 1.0.
        """
        status = JobStatus(result["status"])
        final = {k: v for k, v in (("stage", stage), ("message", message)) if v is not None}
        with self._writing() as c:
            now = self._now(c)
            if not self._fenced(c, job, now, "finished", jobs.c.cancel_requested.is_(False),
                                status=status.value, finished_at=now,
                                progress=1.0, eta_s=0.0, lease_expires_at=None, **final,
                                error=result.get("reason") if status is not JobStatus.succeeded else None):
                if self._cancel_if_requested(c, job, now, "it finished before its worker saw the request; "
                                                          "the result was discarded"):
                    return JobStatus.cancelled.value
                self._event(c, job.id, job.attempts, "stale_finished_rejected", job.worker_id, None, now)
                return None
            if job.kind == "planning":  # a plan's result; the design is not changed
                c.execute(update(plans).where(plans.c.job_id == job.id).values(
                    result=result, paths=files.get("paths.json")))
                return status.value
            c.execute(update(designs).where(designs.c.id == job.design_id).values(result=result))
            for name, content in files.items():
                c.execute(insert(artifacts).values(design_id=job.design_id, name=name, content=content,
                                                   job_id=job.id, attempt=job.attempts, created_at=now))
        return status.value

    def cancelled(self, job: Job, detail: str) -> bool:
        """Record that the worker stopped the job on request; False if stale."""
        with self._writing() as c:
            now = self._now(c)
            return self._fenced(c, job, now, "cancelled", status=JobStatus.cancelled.value,
                                finished_at=now, error=detail, lease_expires_at=None)

    def end_attempt(self, job: Job, exc: BaseException) -> Optional[Decision]:
        """Apply the retry policy to an attempt that raised; None if the write was stale.

        A job the user asked to cancel while it ran is not re-queued (nor handed back): it
        ends cancelled (``Action.cancel``), as :meth:`finish` ends it when the attempt
        finished first."""
        decision = decide(exc, job)
        with self._writing() as c:
            now = self._now(c)
            if decision.action is Action.requeue and self._cancel_if_requested(
                    c, job, now, f"its attempt ended first: {decision.reason}"):
                return Decision(Action.cancel, f"cancelled by request instead of: {decision.reason}")
            return decision if self._apply(c, job, decision, now) else None

    # ---- helpers --------------------------------------------------------------------

    def _apply(self, c: Connection, job: Job, d: Decision, now: float) -> bool:
        if d.action is Action.fail:
            return self._fenced(c, job, now, "failed", status=JobStatus.failed.value, error=d.reason,
                                finished_at=now, lease_expires_at=None)
        refund = {"attempts": jobs.c.attempts - 1} if d.refund else {}  # a hand-back spends no attempt
        return self._fenced(c, job, now, "requeued", status=JobStatus.queued.value, error=d.reason,
                            not_before=now + d.delay_s, lease_token=None, lease_expires_at=None,
                            worker_id=None, stage=None, progress=0.0, message=None, eta_s=None, **refund)

    def _cancel_if_requested(self, c: Connection, job: Job, now: float, why: str) -> bool:
        """End ``job``'s attempt as cancelled if the user asked to cancel it (and its lease
        holds): a cancel wins over the outcome the attempt was about to record."""
        return self._fenced(c, job, now, "cancelled", jobs.c.cancel_requested.is_(True),
                            status=JobStatus.cancelled.value, finished_at=now, lease_expires_at=None,
                            error=f"cancelled by request ({why})")

    def _fenced(self, c: Connection, job: Job, now: float, kind: str, *also: Any, **values: Any) -> bool:
        """Update the job only if ``job``'s lease still holds (and the conditions ``also``);
        log the event, or the rejection of a stale write (not of an unmet condition)."""
        n = c.execute(update(jobs).where(
            jobs.c.id == job.id, jobs.c.lease_token == job.lease_token,
            jobs.c.status == JobStatus.running.value, *also).values(**values)).rowcount
        if n == 1 or not also:
            self._event(c, job.id, job.attempts, kind if n == 1 else f"stale_{kind}_rejected",
                        job.worker_id, values.get("error"), now)
        return n == 1

    @staticmethod
    def _event(c: Connection, job_id: str, attempt: int, kind: str, worker_id: Optional[str],
               detail: Optional[str], now: float) -> None:
        c.execute(insert(events).values(job_id=job_id, attempt=attempt, kind=kind,
                                        worker_id=worker_id, detail=detail, at=now))

    def job_events(self, job_id: str) -> list[dict]:
        """The audit log of one job, oldest first."""
        with self.engine.connect() as c:
            rows = c.execute(select(events).where(events.c.job_id == job_id)
                             .order_by(events.c.id)).mappings().all()
        return [dict(r) for r in rows]
