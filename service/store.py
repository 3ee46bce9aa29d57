"""The one place that talks to the database (SQLAlchemy 2.x Core): :class:`Store`.

The API's side is here (designs, plans, artifacts, cancel requests, purges); the worker's
side is :class:`service.queue.JobQueue`, the schema and the engine :mod:`service.tables`,
the objects it returns :mod:`service.records`.  SQLite (default) runs in WAL mode with a
busy timeout, and every write is one short ``BEGIN IMMEDIATE`` transaction, so writers
serialize instead of failing on lock upgrades.  Callers see plain objects
(:class:`~service.jobs.Job`, :class:`~service.records.Design`), never rows or sessions.
"""
from __future__ import annotations

import json
import os
import uuid
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator, Optional

from sqlalchemy import JSON, Connection, Engine, Text, cast, func, insert, select, text, type_coerce, update
from sqlalchemy.engine import make_url
from sqlalchemy.exc import IntegrityError

from modsynth.service.jobs import Job, JobStatus
from modsynth.service.presence import DatabaseUnavailable, Presence, presence_metadata
from modsynth.service.queue import JobQueue
from modsynth.service.records import Design, DesignSummary, Plan, QuotaReached, StoredSpec, spec_hash, spec_summary
from modsynth.service.tables import (JOB_BY_ID, SCHEMA_LOCK_KEY, add_missing_columns, artifacts, designs, events, jobs,
                            make_engine, metadata, plans)


def _json_text(c: Connection, text_value: str):
    """A JSON column's value from its JSON text, stored as is (never parsed in this process)."""
    return (type_coerce(text_value, Text) if c.dialect.name == "sqlite"
            else cast(type_coerce(text_value, Text), JSON))


class Store(JobQueue, Presence):
    """Designs, jobs and artifacts over one engine.  Create with :meth:`open`."""

    def __init__(self, engine: Engine):
        self.engine = engine
        self._write = engine.execution_options(immediate=True)  # one short write transaction
        self._snapshot = engine.execution_options(snapshot=True)  # reads of several statements
        db = make_url(str(engine.url)).database if engine.dialect.name == "sqlite" else None
        self.db_file: Optional[Path] = Path(db).resolve() if db and db != ":memory:" else None
        self._identity: Optional[tuple[int, int]] = None  # (st_dev, st_ino) of db_file once open

    def _file_identity(self) -> Optional[tuple[int, int]]:
        try:
            st = os.stat(self.db_file) if self.db_file else None
        except FileNotFoundError:
            return None
        return (st.st_dev, st.st_ino) if st else None

    def check_file(self) -> None:
        """DatabaseUnavailable if the SQLite file is gone or is not the one opened (an open
        connection would go on writing into the deleted file: acknowledged work, lost)."""
        if self._identity is not None and self._file_identity() != self._identity:
            raise DatabaseUnavailable(f"the database file {self.db_file} was deleted or replaced "
                                      "since the service started; restart it")

    @contextmanager
    def _writing(self) -> Iterator[Connection]:
        """One short write transaction, on the database file this store opened."""
        self.check_file()
        with self._write.begin() as c:
            yield c

    @classmethod
    def open(cls, url: str) -> "Store":
        """Connect to ``url`` and create the schema if it does not exist."""
        store = cls(make_engine(url))
        with store._write.begin() as c:
            if c.dialect.name == "postgresql":  # API and workers may start at once
                c.execute(text("SELECT pg_advisory_xact_lock(:k)"), {"k": SCHEMA_LOCK_KEY})
            metadata.create_all(c, checkfirst=True)
            presence_metadata.create_all(c, checkfirst=True)
            add_missing_columns(c)
        store._identity = store._file_identity()
        return store

    def close(self) -> None:
        self.engine.dispose()

    # ---- the API's side -------------------------------------------------------------

    def create_design(self, spec: dict | StoredSpec, max_attempts: int,
                      idempotency_key: Optional[str] = None,
                      revision_of: Optional[str] = None, owner: Optional[str] = None,
                      key_ttl_s: Optional[float] = None, quota: Optional[int] = None) -> tuple[Design, bool]:
        """Store a design and queue its job; with a known key, return that design instead.

        Returns ``(design, created)``.  The caller compares ``design.spec_hash`` to detect
        a key reused with a different spec.  ``revision_of``: the design is a revision of
        that one, made by a job of kind ``mapping`` (else ``design``).  ``owner``: the API
        key's name; idempotency keys are scoped to it.  ``key_ttl_s``: a key older than
        this [s] has expired: it is released from its design and means a new request.
        ``quota``: :class:`QuotaReached` if ``owner`` already keeps that many designs and plans.
        """
        if idempotency_key is not None and owner is not None:
            idempotency_key = f"{owner}\x1f{idempotency_key}"  # one namespace per owner
        if idempotency_key is not None:
            existing = self._design_by_key(idempotency_key)
            if existing is not None and key_ttl_s is not None:
                with self._writing() as c:  # on the queue's clock (the server's on PostgreSQL)
                    if self._now(c) - existing.created_at > key_ttl_s:  # the old design keeps all but the key
                        c.execute(update(designs).where(designs.c.id == existing.id).values(idempotency_key=None))
                        existing = None
            if existing is not None:
                return existing, False
        design_id, job_id = uuid.uuid4().hex, uuid.uuid4().hex
        try:
            with self._writing() as c:
                self._admit(c, owner, quota)
                now = self._now(c)
                stored = spec if isinstance(spec, StoredSpec) else StoredSpec(
                    json.dumps(spec), spec_hash(spec), spec_summary(spec), spec.get("name"))
                c.execute(insert(designs).values(
                    id=design_id, name=stored.name, spec=_json_text(c, stored.text), spec_hash=stored.hash, summary=stored.summary,
                    idempotency_key=idempotency_key, job_id=job_id, created_at=now, revision_of=revision_of,
                    owner=owner))
                self._queue(c, job_id, design_id, max_attempts, "mapping" if revision_of else "design", now)
        except IntegrityError:  # a concurrent request with the same key won the race
            existing = self._design_by_key(idempotency_key) if idempotency_key else None
            if existing is None:
                raise
            return existing, False
        design = self.get_design(design_id, with_spec=False)
        assert design is not None
        return design, True

    def _queue(self, c: Connection, job_id: str, design_id: str, max_attempts: int, kind: str,
               now: float) -> None:
        c.execute(insert(jobs).values(
            id=job_id, design_id=design_id, status=JobStatus.queued.value, progress=0.0, attempts=0,
            max_attempts=max_attempts, created_at=now, not_before=now, cancel_requested=False, kind=kind))
        self._event(c, job_id, 0, "submitted", None, kind, now)

    def create_plan(self, design_id: str, request: dict | str, max_attempts: int, owner: Optional[str] = None,
                    quota: Optional[int] = None) -> Plan:
        """Store a re-plan request for ``design_id``'s arm and queue its ``planning`` job
        (``owner``, ``quota``: as :meth:`create_design`)."""
        plan_id, job_id = uuid.uuid4().hex, uuid.uuid4().hex
        with self._writing() as c:
            self._admit(c, owner, quota)
            now = self._now(c)
            value = _json_text(c, request) if isinstance(request, str) else request  # text: stored as is
            c.execute(insert(plans).values(id=plan_id, design_id=design_id, job_id=job_id, request=value,
                                           created_at=now))
            self._queue(c, job_id, design_id, max_attempts, "planning", now)
        plan = self.get_plan(plan_id)
        assert plan is not None
        return plan

    def get_plan(self, plan_id: str, by_job: bool = False) -> Optional[Plan]:
        """A plan by its id (or by its job's id when ``by_job``), with its job."""
        key = plans.c.job_id if by_job else plans.c.id
        with self._snapshot.connect() as c:
            row = c.execute(select(plans.c.id, plans.c.design_id, plans.c.request, plans.c.created_at,
                                   plans.c.result, plans.c.job_id, plans.c.paths.is_not(None).label("has_paths"))
                            .where(key == plan_id)).mappings().first()
            if row is None:
                return None
            job = c.execute(JOB_BY_ID, {"job_id": row["job_id"]}).mappings().one()
        return Plan(id=row["id"], design_id=row["design_id"], request=row["request"],
                    created_at=row["created_at"], result=row["result"], has_paths=bool(row["has_paths"]),
                    job=Job.from_row(job))

    def get_plan_paths(self, plan_id: str) -> Optional[str]:
        with self.engine.connect() as c:
            return c.execute(select(plans.c.paths).where(plans.c.id == plan_id)).scalar()

    def _design_by_key(self, key: str) -> Optional[Design]:
        with self.engine.connect() as c:
            did = c.execute(select(designs.c.id).where(designs.c.idempotency_key == key)).scalar()
        return None if did is None else self.get_design(did, with_spec=False)

    def get_design(self, design_id: str, with_spec: bool = True) -> Optional[Design]:
        """The design with its job and artifact names; ``with_spec=False``: without the
        spec (``{}``), which is the largest column, so that a read need not parse it."""
        cols = [col for col in designs.c if with_spec or col.name != "spec"]
        with self._snapshot.connect() as c:
            row = c.execute(select(*cols).where(designs.c.id == design_id)).mappings().first()
            if row is None:
                return None
            job = c.execute(select(jobs).where(jobs.c.id == row["job_id"])).mappings().one()
            names = c.execute(select(artifacts.c.name).where(artifacts.c.design_id == design_id)
                              .order_by(artifacts.c.name)).scalars().all()
        return Design(id=row["id"], name=row["name"], spec=row["spec"] if with_spec else {},
                      spec_hash=row["spec_hash"], created_at=row["created_at"], result=row["result"],
                      job=Job.from_row(job), artifacts=tuple(names), revision_of=row["revision_of"],
                      summary=row["summary"], owner=row["owner"])

    def list_designs(self, limit: int, offset: int, status: Optional[str] = None,
                     name: Optional[str] = None, owner: Optional[str] = None) -> tuple[list[DesignSummary], int]:
        """A page of designs, newest first (specs are not loaded), and the total that match.

        status : only designs whose job has this status; name : only designs whose name
        contains this text (case-insensitive); owner : only this API key's designs.
        """
        where = [] if owner is None else [designs.c.owner == owner]
        if status is not None:
            where.append(jobs.c.status == status)
        if name is not None:
            where.append(designs.c.name.icontains(name, autoescape=True))
        joined = designs.join(jobs, jobs.c.id == designs.c.job_id)
        with self._snapshot.connect() as c:
            total = c.execute(select(func.count()).select_from(joined).where(*where)).scalar_one()
            rows = c.execute(
                select(designs.c.id, designs.c.name, designs.c.created_at, designs.c.job_id, jobs.c.status)
                .select_from(joined).where(*where)
                .order_by(designs.c.created_at.desc(), designs.c.id).limit(limit).offset(offset)
            ).mappings().all()
        return [DesignSummary(id=r["id"], name=r["name"], created_at=r["created_at"], job_id=r["job_id"],
                              status=JobStatus(r["status"])) for r in rows], total

    def owner_of(self, object_id: str, kind: str = "design") -> tuple[bool, Optional[str]]:
        """(the object exists, the owner of its design); ``kind``: design, job or plan."""
        table = {"design": designs, "job": jobs, "plan": plans}[kind]
        query = (select(designs.c.owner).where(designs.c.id == object_id) if kind == "design" else
                 select(designs.c.owner).select_from(table.join(designs, designs.c.id == table.c.design_id))
                 .where(table.c.id == object_id))
        with self.engine.connect() as c:
            row = c.execute(query).first()
        return (row is not None, row[0] if row else None)

    def count_designs(self, owner: str) -> int:
        """The designs and plans ``owner`` keeps (what the quota counts)."""
        with self.engine.connect() as c:
            return self._kept(c, owner)

    @staticmethod
    def _kept(c: Connection, owner: str) -> int:
        n = c.execute(select(func.count()).select_from(designs).where(designs.c.owner == owner)).scalar_one()
        return n + c.execute(select(func.count()).select_from(plans.join(designs, designs.c.id == plans.c.design_id))
                             .where(designs.c.owner == owner)).scalar_one()

    def _admit(self, c: Connection, owner: Optional[str], quota: Optional[int]) -> None:
        """In the write transaction that stores a new design or plan: QuotaReached when
        ``owner`` already keeps ``quota`` of them (on PostgreSQL under a lock per owner, so
        concurrent requests cannot both pass)."""
        if owner is None or not quota:
            return
        if c.dialect.name == "postgresql":
            c.execute(text("SELECT pg_advisory_xact_lock(hashtext(:o))"), {"o": f"quota:{owner}"})
        if self._kept(c, owner) >= quota:
            raise QuotaReached(quota)

    def delete_design(self, design_id: str) -> Optional[JobStatus]:
        """Delete a design whose jobs all ended, with its artifacts, plans, jobs and events.
        Returns None if deleted (or unknown), else the status of a job still queued/running."""
        with self._writing() as c:
            return self._delete(c, design_id)

    def _delete(self, c: Connection, design_id: str) -> Optional[JobStatus]:
        live = c.execute(select(jobs.c.status).where(
            jobs.c.design_id == design_id,
            jobs.c.status.in_([JobStatus.queued.value, JobStatus.running.value])).limit(1)).scalar()
        if live is not None:
            return JobStatus(live)
        job_ids = select(jobs.c.id).where(jobs.c.design_id == design_id).scalar_subquery()
        c.execute(events.delete().where(events.c.job_id.in_(job_ids)))
        c.execute(artifacts.delete().where(artifacts.c.design_id == design_id))
        c.execute(plans.delete().where(plans.c.design_id == design_id))
        c.execute(jobs.delete().where(jobs.c.design_id == design_id))
        c.execute(designs.delete().where(designs.c.id == design_id))
        return None

    def purge_before(self, cutoff: float, batch: int = 100) -> int:
        """Delete up to ``batch`` designs made before ``cutoff`` [s since the epoch] whose jobs
        all ended (the retention setting); how many."""
        with self.engine.connect() as c:
            old = c.execute(select(designs.c.id).where(designs.c.created_at < cutoff)
                            .order_by(designs.c.created_at).limit(batch)).scalars().all()
        n = 0
        for design_id in old:
            with self._writing() as c:
                n += self._delete(c, design_id) is None
        return n

    def get_job(self, job_id: str) -> Optional[Job]:
        with self.engine.connect() as c:
            row = c.execute(JOB_BY_ID, {"job_id": job_id}).mappings().first()
        return None if row is None else Job.from_row(row)

    def get_jobs(self, job_ids: list[str]) -> dict[str, Job]:
        """Several jobs in one query (the ones that exist), by id."""
        with self.engine.connect() as c:
            rows = c.execute(select(jobs).where(jobs.c.id.in_(job_ids))).mappings().all()
        return {r["id"]: Job.from_row(r) for r in rows}

    def get_artifact(self, design_id: str, name: str) -> Optional[str]:
        with self.engine.connect() as c:
            return c.execute(select(artifacts.c.content).where(
                artifacts.c.design_id == design_id, artifacts.c.name == name)).scalar()

    def request_cancel(self, job_id: str) -> Optional[Job]:
        """Cancel a queued job now; flag a running one for its worker; leave finished ones."""
        with self._writing() as c:
            now = self._now(c)
            row = c.execute(select(jobs).where(jobs.c.id == job_id).with_for_update()).mappings().first()
            if row is None:
                return None
            job = Job.from_row(row)
            if job.status is JobStatus.queued:
                c.execute(update(jobs).where(jobs.c.id == job_id).values(
                    status=JobStatus.cancelled.value, cancel_requested=True, finished_at=now))
                self._event(c, job_id, job.attempts, "cancelled", None, "while queued", now)
            elif job.status is JobStatus.running and not job.cancel_requested:
                c.execute(update(jobs).where(jobs.c.id == job_id).values(cancel_requested=True))
                self._event(c, job_id, job.attempts, "cancel_requested", None, None, now)
            row = c.execute(select(jobs).where(jobs.c.id == job_id)).mappings().one()
        return Job.from_row(row)
