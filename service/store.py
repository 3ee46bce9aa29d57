"""The one module that talks to the database (SQLAlchemy 2.x Core).

Tables ``designs``, ``jobs`` (the queue itself), ``artifacts`` and ``events`` (an
append-only audit log of each job's attempts).  SQLite (default) runs in WAL mode with
a busy timeout, and every write is one short ``BEGIN IMMEDIATE`` transaction, so
writers serialize instead of failing on lock upgrades.  On PostgreSQL, claims lock the
candidate row ``FOR UPDATE SKIP LOCKED`` so concurrent workers never wait on each other.

Every write a worker makes is fenced by the attempt's ``lease_token``: once a lease has
expired and the job was re-queued (or re-claimed), the old holder's writes match no row
and are rejected.  Callers see plain objects (:class:`~service.jobs.Job`,
:class:`Design`), never rows or sessions.
"""
from __future__ import annotations

import hashlib
import json
import os
import sqlite3
import time
import uuid
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator, Optional

from sqlalchemy import (JSON, Boolean, Column, Connection, Engine, Float, ForeignKey, Index,
                        Integer, MetaData, String, Table, Text, bindparam, case, cast, create_engine, event,
                        func, insert, inspect, select, text, type_coerce, update)
from sqlalchemy.engine import make_url
from sqlalchemy.exc import IntegrityError
from sqlalchemy.schema import CreateColumn

from service.jobs import Job, JobStatus
from service.presence import DatabaseUnavailable, Presence, presence_metadata
from service.retry import Action, Decision, LeaseExpired, decide

metadata = MetaData()
SCHEMA_LOCK_KEY = 0x6D6F6473  # "mods": serializes concurrent schema creation on PostgreSQL

designs = Table(
    "designs", metadata,
    Column("id", String(32), primary_key=True),
    Column("name", String(200)),
    Column("spec", JSON, nullable=False),
    Column("spec_hash", String(64), nullable=False),
    Column("idempotency_key", String(200), unique=True),
    Column("job_id", String(32), nullable=False),
    Column("created_at", Float, nullable=False),
    Column("result", JSON),
    Column("revision_of", String(32)),  # a mapping's revision: the design it re-maps
    Column("summary", JSON),  # a few fields of the spec: a design read need not parse the spec
    Column("owner", String(100), index=True),  # the API key's name that made it (None: auth off)
)

jobs = Table(
    "jobs", metadata,
    Column("id", String(32), primary_key=True),
    Column("design_id", String(32), ForeignKey("designs.id"), nullable=False),
    Column("status", String(16), nullable=False),
    Column("stage", String(32)),
    Column("progress", Float, nullable=False, default=0.0),
    Column("attempts", Integer, nullable=False, default=0),
    Column("max_attempts", Integer, nullable=False),
    Column("error", Text),
    Column("created_at", Float, nullable=False),
    Column("started_at", Float),
    Column("finished_at", Float),
    Column("not_before", Float, nullable=False),
    Column("lease_token", String(32)),
    Column("lease_expires_at", Float),
    Column("worker_id", String(100)),
    Column("cancel_requested", Boolean, nullable=False, default=False),
    Column("kind", String(16), nullable=False, default="design", server_default="design"),
    Column("message", Text),
    Column("eta_s", Float),
    Index("ix_jobs_queue", "status", "not_before", "created_at"),
)

plans = Table(  # a re-plan of a design's arm for new targets (a job of kind "planning")
    "plans", metadata,
    Column("id", String(32), primary_key=True),
    Column("design_id", String(32), ForeignKey("designs.id"), nullable=False),
    Column("job_id", String(32), nullable=False, unique=True),
    Column("request", JSON, nullable=False),
    Column("created_at", Float, nullable=False),
    Column("result", JSON),
    Column("paths", Text),
)

artifacts = Table(
    "artifacts", metadata,
    Column("design_id", String(32), ForeignKey("designs.id"), primary_key=True),
    Column("name", String(64), primary_key=True),
    Column("content", Text, nullable=False),
    Column("job_id", String(32), nullable=False),
    Column("attempt", Integer, nullable=False),
    Column("created_at", Float, nullable=False),
)

events = Table(
    "events", metadata,
    Column("id", Integer, primary_key=True, autoincrement=True),
    Column("job_id", String(32), nullable=False, index=True),
    Column("attempt", Integer, nullable=False),
    Column("kind", String(32), nullable=False),
    Column("worker_id", String(100)),
    Column("detail", Text),
    Column("at", Float, nullable=False),
)


_JOB_BY_ID = select(jobs).where(jobs.c.id == bindparam("job_id"))


@dataclass(frozen=True)
class Design:
    """A design with its job's status; ``result`` is the ``result.json`` document once done."""

    id: str
    name: Optional[str]
    spec: dict
    spec_hash: str
    created_at: float
    result: Optional[dict]
    job: Job
    artifacts: tuple[str, ...]
    revision_of: Optional[str] = None
    summary: Optional[dict] = None  # see :func:`spec_summary`; ``spec`` is {} when not loaded
    owner: Optional[str] = None  # the name of the API key that made it


@dataclass(frozen=True)
class StoredSpec:
    """A validated spec ready to store: its canonical JSON ``text`` (so the API process
    need not build the document), :func:`spec_hash`, :func:`spec_summary` and name."""

    text: str
    hash: str
    summary: dict
    name: Optional[str]


def spec_summary(spec: dict) -> dict:
    """The spec's fields a design view shows (stored beside the spec, which may be MBs)."""
    return {"name": spec.get("name"), "n_task_locations": len(spec.get("task_locations", [])),
            "n_obstacles": len(spec.get("obstacles", [])), "dof_candidates": spec.get("dof_candidates", []),
            "payload_kg": spec.get("payload_kg", 0.0), "seed": spec.get("seed", 0)}


@dataclass(frozen=True)
class Plan:
    """A re-plan of design ``design_id``'s arm: the request, its job and, once done, the result."""

    id: str
    design_id: str
    request: dict
    created_at: float
    result: Optional[dict]
    has_paths: bool
    job: Job


@dataclass(frozen=True)
class DesignSummary:
    """A design as listed: no spec, no result."""

    id: str
    name: Optional[str]
    created_at: float
    job_id: str
    status: JobStatus


@dataclass(frozen=True)
class Beat:
    """A heartbeat's answer: does the worker still hold the lease, was cancel asked?"""

    held: bool
    cancel_requested: bool


def spec_hash(spec: dict) -> str:
    """SHA-256 of the canonical JSON of a spec (idempotency replays must match it)."""
    return hashlib.sha256(json.dumps(spec, sort_keys=True, separators=(",", ":")).encode()).hexdigest()


def make_engine(url: str) -> Engine:
    """An engine for ``url``; SQLite gets WAL, busy_timeout and BEGIN IMMEDIATE on writes."""
    if make_url(url).get_backend_name() != "sqlite":
        return create_engine(url, pool_pre_ping=True)
    db = make_url(url).database
    if db and db != ":memory:":
        Path(db).parent.mkdir(parents=True, exist_ok=True)
    engine = create_engine(url, connect_args={"timeout": 30})

    @event.listens_for(engine, "connect")
    def _connect(dbapi_conn: Any, _record: Any) -> None:
        dbapi_conn.isolation_level = None  # pysqlite autocommit; we emit BEGIN ourselves
        cur = dbapi_conn.cursor()
        for pragma in ("busy_timeout=30000", "synchronous=NORMAL", "foreign_keys=ON"):
            cur.execute(f"PRAGMA {pragma}")
        _wal(cur)
        cur.close()

    @event.listens_for(engine, "begin")
    def _begin(conn: Connection) -> None:
        opts = conn.get_execution_options()
        if opts.get("immediate"):
            conn.exec_driver_sql("BEGIN IMMEDIATE")
        elif opts.get("snapshot"):
            conn.exec_driver_sql("BEGIN")
        # else: a one-statement read, atomic by itself (the hot path of GET /jobs/{id})

    return engine


def _wal(cur: Any, tries: int = 100) -> None:
    """Switch a SQLite file to WAL (persistent; a no-op once done).

    Connections converting a fresh file at the same moment deadlock on the lock upgrade,
    and SQLite answers one of them SQLITE_BUSY at once, without the busy handler: retry.
    """
    for k in range(tries):
        try:
            if cur.execute("PRAGMA journal_mode").fetchone()[0] == "wal":
                return
            cur.execute("PRAGMA journal_mode=WAL")
        except sqlite3.OperationalError:
            if k == tries - 1:
                raise
            time.sleep(0.05)


def _add_missing_columns(c: Connection) -> None:
    """Add the columns of ``metadata`` that an existing database lacks (each has a default
    or is nullable), so a database file made by an older version keeps working."""
    have = inspect(c)
    for table in metadata.sorted_tables:
        present = {col["name"] for col in have.get_columns(table.name)}
        for col in table.columns:
            if col.name not in present:
                c.execute(text(f"ALTER TABLE {table.name} ADD COLUMN {CreateColumn(col).compile(dialect=c.dialect)}"))


def host_clock() -> float:
    """This host's clock [s since the epoch]: the queue's clock on SQLite."""
    return time.time()


class Store(Presence):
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
            _add_missing_columns(c)
        store._identity = store._file_identity()
        return store

    def close(self) -> None:
        self.engine.dispose()

    # ---- the API's side -------------------------------------------------------------

    def create_design(self, spec: dict | StoredSpec, max_attempts: int,
                      idempotency_key: Optional[str] = None,
                      revision_of: Optional[str] = None, owner: Optional[str] = None,
                      key_ttl_s: Optional[float] = None) -> tuple[Design, bool]:
        """Store a design and queue its job; with a known key, return that design instead.

        Returns ``(design, created)``.  The caller compares ``design.spec_hash`` to detect
        a key reused with a different spec.  ``revision_of``: the design is a revision of
        that one, made by a job of kind ``mapping`` (else ``design``).  ``owner``: the API
        key's name; idempotency keys are scoped to it.  ``key_ttl_s``: a key older than
        this [s] has expired: it is released from its design and means a new request.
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
                now = self._now(c)
                stored = spec if isinstance(spec, StoredSpec) else StoredSpec(
                    json.dumps(spec), spec_hash(spec), spec_summary(spec), spec.get("name"))
                text_value = (type_coerce(stored.text, Text) if c.dialect.name == "sqlite"  # stored as is
                              else cast(type_coerce(stored.text, Text), JSON))
                c.execute(insert(designs).values(
                    id=design_id, name=stored.name, spec=text_value, spec_hash=stored.hash, summary=stored.summary,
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

    def create_plan(self, design_id: str, request: dict, max_attempts: int) -> Plan:
        """Store a re-plan request for ``design_id``'s arm and queue its ``planning`` job."""
        plan_id, job_id = uuid.uuid4().hex, uuid.uuid4().hex
        with self._writing() as c:
            now = self._now(c)
            c.execute(insert(plans).values(id=plan_id, design_id=design_id, job_id=job_id, request=request,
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
            job = c.execute(_JOB_BY_ID, {"job_id": row["job_id"]}).mappings().one()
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

    def owner_of(self, design_id: str) -> tuple[bool, Optional[str]]:
        """(the design exists, its owner)."""
        with self.engine.connect() as c:
            row = c.execute(select(designs.c.owner).where(designs.c.id == design_id)).first()
        return (row is not None, row[0] if row else None)

    def count_designs(self, owner: str) -> int:
        with self.engine.connect() as c:
            return c.execute(select(func.count()).select_from(designs).where(designs.c.owner == owner)).scalar_one()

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
            row = c.execute(_JOB_BY_ID, {"job_id": job_id}).mappings().first()
        return None if row is None else Job.from_row(row)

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

    # ---- the worker's side ----------------------------------------------------------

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
               message: Optional[str] = None) -> bool:
        """Store the result and artifacts of the attempt holding the lease; False if stale.

        stage, message : the last stage that ran and the outcome's summary (kept as they
        are when None); progress ends at 1.0.
        """
        status = JobStatus(result["status"])
        final = {k: v for k, v in (("stage", stage), ("message", message)) if v is not None}
        with self._writing() as c:
            now = self._now(c)
            if not self._fenced(c, job, now, "finished", status=status.value, finished_at=now,
                                progress=1.0, eta_s=0.0, lease_expires_at=None, **final,
                                error=result.get("reason") if status is not JobStatus.succeeded else None):
                return False
            if job.kind == "planning":  # a plan's result; the design is not changed
                c.execute(update(plans).where(plans.c.job_id == job.id).values(
                    result=result, paths=files.get("paths.json")))
                return True
            c.execute(update(designs).where(designs.c.id == job.design_id).values(result=result))
            for name, content in files.items():
                c.execute(insert(artifacts).values(design_id=job.design_id, name=name, content=content,
                                                   job_id=job.id, attempt=job.attempts, created_at=now))
        return True

    def cancelled(self, job: Job, detail: str) -> bool:
        """Record that the worker stopped the job on request; False if stale."""
        with self._writing() as c:
            now = self._now(c)
            return self._fenced(c, job, now, "cancelled", status=JobStatus.cancelled.value,
                                finished_at=now, error=detail, lease_expires_at=None)

    def end_attempt(self, job: Job, exc: BaseException) -> Optional[Decision]:
        """Apply the retry policy to an attempt that raised; None if the write was stale."""
        decision = decide(exc, job)
        with self._writing() as c:
            now = self._now(c)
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

    def _fenced(self, c: Connection, job: Job, now: float, kind: str, **values: Any) -> bool:
        """Update the job only if ``job``'s lease still holds; log the event or the rejection."""
        n = c.execute(update(jobs).where(
            jobs.c.id == job.id, jobs.c.lease_token == job.lease_token,
            jobs.c.status == JobStatus.running.value).values(**values)).rowcount
        detail = values.get("error")
        self._event(c, job.id, job.attempts, kind if n == 1 else f"stale_{kind}_rejected",
                    job.worker_id, detail, now)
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
