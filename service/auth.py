"""Optional API keys, ownership and a per-key rate limit.

Off unless ``MODSYNTH_API_KEYS`` (``name=key,name=key``) is set; ``MODSYNTH_ADMIN_KEYS``
(same form) names keys that see every design.  A request sends its key as
``X-API-Key: <key>`` (or ``Authorization: Bearer <key>``).  Each design belongs to the
name of the key that made it; list, read, cancel and delete see only one's own designs
(another's is a 404, as an unknown id).  Writes (POST, DELETE) are rate limited per key
(per client address when auth is off): ``MODSYNTH_RATE_PER_MIN`` in a token bucket;
over it is a 429 with ``Retry-After``.
"""
from __future__ import annotations

import hmac
import threading
import time
from contextvars import ContextVar
from dataclasses import dataclass
from typing import Annotated, Optional

from fastapi import Depends, Request
from fastapi.security import APIKeyHeader

from modsynth.service.errors import ServiceError

API_KEY_HEADER = APIKeyHeader(name="X-API-Key", auto_error=False,
                              description="an API key of MODSYNTH_API_KEYS (only when keys are configured)")


class Unauthorized(ServiceError):
    """a missing or unknown API key (only when keys are configured)"""

    status_code, code = 401, "unauthorized"
    headers = {"WWW-Authenticate": "ApiKey"}


class TooManyRequests(ServiceError):
    """over the rate limit or the design quota; retry after `Retry-After` seconds"""

    status_code, code = 429, "too_many_requests"

    def __init__(self, message: str, retry_after_s: float):
        super().__init__(message)
        self.headers = {"Retry-After": str(max(1, int(retry_after_s + 0.999)))}


@dataclass(frozen=True)
class Caller:
    """Who is calling: ``name`` of the key (None: auth is off), ``admin`` sees all."""

    name: Optional[str]
    admin: bool

    def may_see(self, owner: Optional[str]) -> bool:
        return self.name is None or self.admin or owner == self.name

    @property
    def scope(self) -> Optional[str]:
        """The owner a listing is limited to (None: every design)."""
        return None if self.name is None or self.admin else self.name


OPEN = Caller(name=None, admin=True)
CALLER: ContextVar[Caller] = ContextVar("modsynth_caller", default=OPEN)


def parse_keys(text: Optional[str]) -> dict[str, str]:
    """``"alice=k1,bob=k2"`` -> {key: name}; ValueError naming a malformed entry."""
    out: dict[str, str] = {}
    for item in filter(None, (p.strip() for p in (text or "").split(","))):
        name, sep, key = item.partition("=")
        if not sep or not name.strip() or len(key.strip()) < 8:
            raise ValueError(f"API key entry {item.split('=')[0]!r}: expected name=key with a key of at least 8 characters")
        out[key.strip()] = name.strip()
    return out


class RateLimit:
    """A token bucket per client: ``per_min`` writes a minute, bursts up to ``per_min``."""

    def __init__(self, per_min: int):
        self.rate, self.burst = per_min / 60.0, float(per_min)
        self._buckets: dict[str, tuple[float, float]] = {}
        self._lock = threading.Lock()

    def take(self, who: str) -> float:
        """0 if a write is allowed now, else the seconds until one is."""
        now = time.monotonic()
        with self._lock:
            tokens, at = self._buckets.get(who, (self.burst, now))
            tokens = min(self.burst, tokens + (now - at) * self.rate)
            if tokens >= 1.0:
                self._buckets[who] = (tokens - 1.0, now)
                return 0.0
            self._buckets[who] = (tokens, now)
            return (1.0 - tokens) / self.rate


def _key_of(request: Request, header: Optional[str]) -> Optional[str]:
    if header:
        return header
    auth = request.headers.get("authorization", "")
    return auth[7:].strip() if auth[:7].lower() == "bearer " else None


async def authenticate(request: Request, key: Annotated[Optional[str], Depends(API_KEY_HEADER)] = None) -> Caller:
    """The route dependency: who calls (401 if keys are configured and this one is not
    known), and the write rate limit.  Async, so the caller it sets is seen by the route."""
    state = request.app.state
    caller = OPEN
    if state.api_keys:
        given = _key_of(request, key)
        name = next((n for k, n in state.api_keys.items() if given and hmac.compare_digest(k, given)), None)
        if name is None:
            raise Unauthorized("a valid API key is required (header X-API-Key)")
        caller = Caller(name=name, admin=name in state.admin_names)
    if request.method in ("POST", "DELETE") and state.rate_limit is not None:
        who = caller.name or (request.client.host if request.client else "?")
        wait = state.rate_limit.take(who)
        if wait:
            raise TooManyRequests(f"over the rate limit of {state.settings.rate_per_min} writes a minute", wait)
    CALLER.set(caller)
    return caller


def caller() -> Caller:
    """The caller of the current request (set by :func:`authenticate`)."""
    return CALLER.get()
