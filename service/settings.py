"""Service settings, read once from the environment (prefix ``MODSYNTH_``) and passed in.

``MODSYNTH_DATA_DIR`` (default ``./data``) holds the SQLite file; set
``MODSYNTH_DATABASE_URL`` (e.g. ``postgresql+psycopg://user@host:5432/db``) to use
PostgreSQL instead.  Nothing here opens a connection.
"""
from __future__ import annotations

from pathlib import Path
from typing import Optional

from pydantic import Field, model_validator
from pydantic_settings import BaseSettings, SettingsConfigDict


class Settings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="MODSYNTH_", extra="ignore")

    data_dir: Path = Path("./data")
    database_url: Optional[str] = None
    max_body_bytes: int = Field(default=8 * 1024 * 1024, gt=0, description="413 above this")
    body_timeout_s: float = Field(default=30.0, gt=0, description="408 if a body takes longer to arrive [s]")
    header_timeout_s: float = Field(default=10.0, gt=0, description="serve closes a connection whose request "
                                    "head has not all arrived within this [s]")
    max_connections: int = Field(default=1024, ge=16, description="serve's bound on open connections")
    max_attempts: int = Field(default=3, ge=1)
    lease_s: float = Field(default=30.0, gt=0, description="a job whose lease is older is re-queued")
    heartbeat_s: float = Field(default=2.0, gt=0, description="lease renewal and cancel check period")
    poll_s: float = Field(default=0.5, gt=0, description="idle worker's queue polling period")
    grace_s: float = Field(default=20.0, ge=0, description="SIGTERM: time a running job may finish")
    attempt_memory_mb: int = Field(default=4096, ge=0, description="address-space limit of one attempt's "
                                   "engine process [MiB]; 0: no limit")
    attempt_grace_s: float = Field(default=120.0, ge=0, description="an attempt still running this long past "
                                   "its spec's time_limit_s is killed and fails [s]; 0: no hard limit")
    min_free_mb: int = Field(default=100, ge=0, description="/readyz: free disk beside the SQLite file [MiB]")
    readyz_workers: bool = Field(default=True, description="/readyz: require a fresh worker heartbeat")
    api_keys: Optional[str] = Field(default=None, description="name=key,...: API keys; unset: no authentication")
    admin_keys: Optional[str] = Field(default=None, description="name=key,...: keys that see every design")
    rate_per_min: int = Field(default=120, ge=0, description="writes (POST, DELETE) a minute per key; 0: no limit")
    quota_designs: int = Field(default=0, ge=0, description="designs and plans a key may keep; 0: no quota")
    retention_days: float = Field(default=0, ge=0, description="serve purges ended designs older than this; 0: keep")
    idempotency_ttl_s: float = Field(default=86400.0, ge=0, description="an Idempotency-Key older than this [s] "
                                     "has expired (a new request); 0: keys never expire")
    worker_nice: int = Field(default=10, ge=0, le=19, description="added to the workers' niceness")

    @model_validator(mode="after")
    def _heartbeat_within_lease(self) -> "Settings":
        if self.heartbeat_s * 2 > self.lease_s:
            raise ValueError(f"heartbeat_s ({self.heartbeat_s}) must be at most half of lease_s "
                             f"({self.lease_s}), or a live worker could lose its lease")
        return self

    def url(self) -> str:
        """The SQLAlchemy URL: ``database_url`` or ``sqlite:///<data_dir>/modsynth.db``."""
        if self.database_url:
            return self.database_url
        return f"sqlite:///{(self.data_dir / 'modsynth.db').resolve()}"
