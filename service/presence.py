"""Worker presence and the readiness checks of ``GET /readyz`` (a mixin of
:class:`service.store.Store`, which provides ``_writing``, ``_write``, ``_now``,
``check_file`` and ``db_file``)."""
from __future__ import annotations

import shutil
from typing import Any, Optional

from sqlalchemy import Column, Float, MetaData, String, Table, func, insert, select, update

presence_metadata = MetaData()

workers = Table(  # presence of the worker processes: /readyz wants a fresh heartbeat
    "workers", presence_metadata,
    Column("id", String(100), primary_key=True),
    Column("heartbeat_at", Float, nullable=False),
)

probes = Table(  # /readyz writes here to prove the database takes writes
    "probes", presence_metadata,
    Column("id", String(32), primary_key=True),
    Column("at", Float, nullable=False),
)


class DatabaseUnavailable(OSError):
    """The database cannot store work now (its file was deleted or replaced, ...)."""



class Presence:
    """Worker heartbeats and readiness over the store's engine."""

    _writing: Any
    _write: Any
    _now: Any
    check_file: Any
    db_file: Any

    def worker_beat(self, worker_id: str) -> None:
        """Record that worker ``worker_id`` is alive now."""
        with self._writing() as c:
            now = self._now(c)
            if not c.execute(update(workers).where(workers.c.id == worker_id).values(heartbeat_at=now)).rowcount:
                c.execute(insert(workers).values(id=worker_id, heartbeat_at=now))

    def worker_gone(self, worker_id: str) -> None:
        with self._writing() as c:
            c.execute(workers.delete().where(workers.c.id == worker_id))

    def readiness(self, fresh_s: float, min_free_bytes: int) -> dict[str, Optional[str]]:
        """Each check of ``GET /readyz`` -> None when it passes, else what is wrong:
        ``database`` (a read and a write), ``database_file`` (the SQLite file is the one
        opened), ``workers`` (a heartbeat within ``fresh_s`` [s]) and ``disk`` (at least
        ``min_free_bytes`` free beside the SQLite file)."""
        checks: dict[str, Optional[str]] = {"database": None, "database_file": None, "workers": None, "disk": None}
        try:
            self.check_file()
        except DatabaseUnavailable as e:
            checks["database_file"] = str(e)
        try:
            with self._write.begin() as c:
                now = self._now(c)
                fresh = c.execute(select(func.count()).select_from(workers)
                                  .where(workers.c.heartbeat_at > now - fresh_s)).scalar_one()
                if not c.execute(update(probes).where(probes.c.id == "readyz").values(at=now)).rowcount:
                    c.execute(insert(probes).values(id="readyz", at=now))
            if not fresh:
                checks["workers"] = f"no worker heartbeat in the last {fresh_s:g} s"
        except Exception as e:  # noqa: BLE001 - any failure of the database is the answer
            checks["database"] = f"the database cannot be read and written: {type(e).__name__}"
        if self.db_file is not None:
            free = shutil.disk_usage(self.db_file.parent if self.db_file.parent.exists() else "/").free
            if free < min_free_bytes:
                checks["disk"] = f"{free // 2**20} MiB free beside the database, under {min_free_bytes // 2**20} MiB"
        return checks

