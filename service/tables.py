"""The database schema (SQLAlchemy Core tables) and the engine factory: SQLite in WAL mode
with a busy timeout and ``BEGIN IMMEDIATE`` writes, PostgreSQL with pre-ping.

Tables ``designs``, ``jobs`` (the queue itself), ``plans``, ``artifacts`` and ``events``
(an append-only audit log of each job's attempts).  Only :mod:`service.store` and
:mod:`service.queue` use them.
"""
from __future__ import annotations

import sqlite3
import time
from pathlib import Path
from typing import Any

from sqlalchemy import (JSON, Boolean, Column, Connection, Engine, Float, ForeignKey, Index, Integer, MetaData,
                        String, Table, Text, bindparam, create_engine, event, inspect, select, text)
from sqlalchemy.engine import make_url
from sqlalchemy.schema import CreateColumn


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


JOB_BY_ID = select(jobs).where(jobs.c.id == bindparam("job_id"))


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


def add_missing_columns(c: Connection) -> None:
    """Add the columns of ``metadata`` that an existing database lacks (each has a default
    or is nullable), so a database file made by an older version keeps working."""
    have = inspect(c)
    for table in metadata.sorted_tables:
        present = {col["name"] for col in have.get_columns(table.name)}
        for col in table.columns:
            if col.name not in present:
                c.execute(text(f"ALTER TABLE {table.name} ADD COLUMN {CreateColumn(col).compile(dialect=c.dialect)}"))
