"""The job: a frozen snapshot of one row of the ``jobs`` table, and its status.

Plain objects only; :mod:`service.store` builds them with :meth:`Job.from_row`.
Times are POSIX seconds (float) from the queue's clock: the database server's on
PostgreSQL, the host's on SQLite (:meth:`service.queue.JobQueue._now`).
"""
from __future__ import annotations

import enum
from dataclasses import dataclass, fields
from typing import Any, Mapping, Optional

JOB_KINDS = ("design", "planning", "mapping")


class JobStatus(str, enum.Enum):
    """Where a job is in its life: queued -> running -> one of the terminal states."""

    queued = "queued"
    running = "running"
    succeeded = "succeeded"
    infeasible = "infeasible"
    failed = "failed"
    cancelled = "cancelled"

    @property
    def terminal(self) -> bool:
        return self not in (JobStatus.queued, JobStatus.running)


@dataclass(frozen=True)
class Job:
    """One job row.  ``lease_token`` fences writes: only its holder may finish the job.

    ``kind`` is one of :data:`JOB_KINDS`: ``design`` (the pipeline on the design's spec),
    ``mapping`` (re-map the parent's DH design to the revision's catalog; ``design_id``
    is the revision) or ``planning`` (re-plan the design's arm for a plan's targets).
    """

    id: str
    design_id: str
    status: JobStatus
    stage: Optional[str]
    progress: float
    attempts: int
    max_attempts: int
    error: Optional[str]
    created_at: float
    started_at: Optional[float]
    finished_at: Optional[float]
    not_before: float
    lease_token: Optional[str]
    lease_expires_at: Optional[float]
    worker_id: Optional[str]
    cancel_requested: bool
    kind: str = "design"
    message: Optional[str] = None  # the latest progress message (or the outcome once done)
    eta_s: Optional[float] = None  # estimated seconds left, from the rate of progress

    @classmethod
    def from_row(cls, row: Mapping[str, Any]) -> "Job":
        """Build from a row mapping (``Row._mapping`` or a dict with the column names)."""
        values = {f.name: row[f.name] for f in fields(cls) if f.name in row}
        values["status"] = JobStatus(values["status"])
        values["cancel_requested"] = bool(values["cancel_requested"])
        return cls(**values)
