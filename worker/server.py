"""The HTTP server of ``modsynth serve``: uvicorn (h11) with limits for slow and many clients,
and logs that cannot flood.

- **Request heads have a deadline.**  uvicorn times out idle keep-alive connections
  (``timeout_keep_alive``) but not a request head that never ends: :class:`GuardedH11`
  closes a connection whose request line and headers have not all arrived within
  ``header_timeout_s`` of the connection (or of the end of its previous response); bytes
  dripped in do not extend it.  h11 bounds the head's size (``h11_max_incomplete_event_size``).
  The body has its own deadline (``MODSYNTH_BODY_TIMEOUT_S``, :class:`service.guards.BodyLimit`).
- **Connections are bounded** (``max_connections``).  Over the bound, the connection that has
  waited longest for its head is closed (a client that sends a whole request at once is
  almost never that one), else the new one: file descriptors never run out, so the accept
  loop never fails, and slots held by half-sent requests go to real clients.
- **Malformed HTTP** (an invalid byte in the target, a bad ``Content-Length``, ...) is answered
  400 in the API's error shape (``{"code": "bad_request", "message", "fields"}``) instead of
  uvicorn's text/plain.
- **Shutdown** (SIGTERM) gives open requests ``SHUTDOWN_S``, then closes them: an event
  stream (``GET /jobs/{id}/events``) lasts as long as its job and must not hold it up.
- **Logs.**  :class:`RepeatLimit` passes at most ``burst`` records of one kind (logger and
  message template) a minute and then says how many it dropped; the access log of polls
  (``GET /jobs/...``, ``/healthz``, ``/readyz``) is at DEBUG.
"""
from __future__ import annotations

import asyncio
import json
import logging
import resource
import socket
import time
from typing import Any, Optional

import h11
from uvicorn.protocols.http.h11_impl import H11Protocol

#: the paths whose GET access-log lines are DEBUG, not INFO (clients poll them)
POLL_PREFIXES = ("/jobs/", "/healthz", "/readyz")
HEAD_BYTES = 16 * 1024
#: on SIGTERM, requests still open (event streams follow a job for as long as it runs) get this long [s]
SHUTDOWN_S = 5.0
#: how many of the oldest waiting connections an eviction looks at
EVICT_SCAN = 256


class GuardedH11(H11Protocol):
    """uvicorn's h11 protocol with a deadline on request heads and a bound on connections
    (both set by :func:`protocol_class`)."""

    header_timeout_s = 10.0
    max_connections = 1024
    #: the connections waiting for a request head, oldest first (one server per process)
    waiting: dict["GuardedH11", None] = {}

    def connection_made(self, transport: asyncio.Transport) -> None:  # type: ignore[override]
        self._head_timer: Optional[asyncio.TimerHandle] = None
        super().connection_made(transport)
        self._await_head()
        if len(self.connections) > self.max_connections:
            self._evict()

    def _evict(self) -> None:
        """Close the connection that has waited longest for a head not yet all received
        (a whole head may be in the kernel's buffer unread, when many arrived at once)."""
        for other in list(self.waiting)[:EVICT_SCAN]:
            if not other._head_pending():
                return other._drop()
        next(iter(self.waiting))._drop()  # self is waiting too: never empty

    def _head_pending(self) -> bool:
        """A whole request head is waiting in the socket, unread (looked at, not consumed)."""
        sock = getattr(self.transport.get_extra_info("socket"), "_sock", None)
        try:
            return sock is not None and b"\r\n\r\n" in sock.recv(HEAD_BYTES, socket.MSG_PEEK | socket.MSG_DONTWAIT)
        except OSError:
            return False

    def data_received(self, data: bytes) -> None:
        super().data_received(data)
        if self.conn.their_state is h11.IDLE and not self.transport.is_closing():
            self._await_head()  # a head still incomplete: its deadline does not move
        else:
            self._head_done()

    def on_response_complete(self) -> None:
        super().on_response_complete()  # arms uvicorn's keep-alive timeout for the next request
        self._head_done()

    def connection_lost(self, exc: Optional[Exception]) -> None:
        self._head_done()
        super().connection_lost(exc)

    def _await_head(self) -> None:
        if self._head_timer is None:
            self._head_timer = self.loop.call_later(self.header_timeout_s, self._drop)
            self.waiting[self] = None

    def _head_done(self) -> None:
        if self._head_timer is not None:
            self._head_timer.cancel()
            self._head_timer = None
        self.waiting.pop(self, None)

    def _drop(self) -> None:
        """Close a connection whose request head is late (or that must give its slot)."""
        self._head_done()
        if not self.transport.is_closing():
            self.transport.abort()  # no lingering: the descriptor is free at once

    def send_400_response(self, msg: str) -> None:
        """A malformed request: 400 in the API's error shape, then close."""
        body = json.dumps({"code": "bad_request", "message": f"malformed HTTP request: {msg}", "fields": []}).encode()
        headers = [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode()),
                   (b"connection", b"close")]
        try:
            for event in (h11.Response(status_code=400, headers=headers, reason=b"Bad Request"), h11.Data(data=body),
                          h11.EndOfMessage()):
                self.transport.write(self.conn.send(event))
        except h11.LocalProtocolError:  # a response had already started: nothing more can be said
            pass
        self.transport.close()


def protocol_class(header_timeout_s: float, max_connections: int) -> type[GuardedH11]:
    return type("ModsynthH11", (GuardedH11,), {"header_timeout_s": header_timeout_s,
                                               "max_connections": max_connections, "waiting": {}})


class RepeatLimit(logging.Filter):
    """At most ``burst`` records of one kind (logger, message template) per ``window_s``;
    the first record of the next window says how many were dropped."""

    def __init__(self, burst: int = 10, window_s: float = 60.0):
        super().__init__()
        self.burst, self.window_s = burst, window_s
        self._seen: dict[tuple[str, Any], list[float]] = {}  # kind -> [window start, passed, dropped]

    def filter(self, record: logging.LogRecord) -> bool:
        kind = (record.name, record.msg if isinstance(record.msg, str) else type(record.msg))
        now = time.monotonic()
        start, passed, dropped = self._seen.get(kind, (now, 0, 0))
        if now - start >= self.window_s:
            if dropped:
                record.msg = f"{record.msg} [{dropped:.0f} more like this dropped in the last {now - start:.0f} s]"
            start, passed, dropped = now, 0, 0
        if len(self._seen) > 10_000:  # bounded memory whatever the messages
            self._seen.clear()
        ok = passed < self.burst
        self._seen[kind] = [start, passed + ok, dropped + (not ok)]
        return ok


class PollsAtDebug(logging.Filter):
    """The access-log line of a poll (GET of a job, /healthz, /readyz) is DEBUG: dropped
    unless the access log is at DEBUG."""

    def filter(self, record: logging.LogRecord) -> bool:
        args = record.args if isinstance(record.args, tuple) else ()
        if len(args) >= 3 and args[1] in ("GET", "HEAD") and str(args[2]).startswith(POLL_PREFIXES):
            record.levelno, record.levelname = logging.DEBUG, "DEBUG"
            return logging.getLogger(record.name).isEnabledFor(logging.DEBUG)
        return True


def quiet_logs() -> None:
    """Install the filters on every handler there is (root's and uvicorn's) and on the
    access logger (call after uvicorn configured its logging)."""
    limit = RepeatLimit()
    for name in ("", "uvicorn", "uvicorn.error", "uvicorn.access", "asyncio"):
        for handler in logging.getLogger(name).handlers:
            handler.addFilter(limit)
    logging.getLogger("uvicorn.access").addFilter(PollsAtDebug())


def raise_fd_limit() -> int:
    """The soft limit of open files raised to the hard one; the new soft limit."""
    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    if soft != hard:
        resource.setrlimit(resource.RLIMIT_NOFILE, (hard, hard))
    return hard


def run_server(app: Any, host: str, port: int, log_level: str, header_timeout_s: float,
               max_connections: int) -> None:
    """Serve ``app`` with uvicorn's h11 protocol, guarded as the module doc says."""
    import uvicorn

    limit = raise_fd_limit()
    config = uvicorn.Config(app, host=host, port=port, log_level=log_level,
                            http=protocol_class(header_timeout_s, min(max_connections, max(limit - 64, 16))),
                            h11_max_incomplete_event_size=HEAD_BYTES, timeout_keep_alive=5,
                            timeout_graceful_shutdown=SHUTDOWN_S)
    quiet_logs()
    uvicorn.Server(config).run()
