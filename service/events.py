"""Live progress of jobs: ``GET /jobs/{id}/events`` (Server-Sent Events) and the ``ETag`` of
``GET /jobs/{id}``.

One :class:`JobFeed` per app reads every followed job in one query per ``period_s`` (in a
thread, never on the event loop), however many clients follow them, and wakes the streams;
each stream sends an ``event: job`` whenever what a client sees changes (status, stage,
progress, message, eta_s), a comment every ``keepalive_s`` so that proxies keep the
connection, and ``event: end`` once the job has ended, then closes.
"""
from __future__ import annotations

import asyncio
import hashlib
import json
import logging
from typing import AsyncIterator, Optional

from fastapi.concurrency import run_in_threadpool

from modsynth.service.jobs import Job
from modsynth.service.store import Store

log = logging.getLogger("modsynth.api")

#: the fields an event carries (and what a change of makes a new event)
EVENT_FIELDS = ("status", "stage", "progress", "message", "eta_s")


def event_data(job: Job) -> dict:
    return {"id": job.id, "status": job.status.value, "stage": job.stage,
            "progress": min(max(job.progress, 0.0), 1.0), "message": job.message, "eta_s": job.eta_s}


def etag(body: bytes) -> str:
    """The strong ETag of a response body."""
    return '"' + hashlib.sha256(body).hexdigest()[:32] + '"'


def matches(if_none_match: Optional[str], tag: str) -> bool:
    """``If-None-Match`` names ``tag`` (or ``*``); weak comparison, as RFC 9110 says for it."""
    if not if_none_match:
        return False
    given = [t.strip().removeprefix("W/") for t in if_none_match.split(",")]
    return "*" in given or tag in given


class JobFeed:
    """The followed jobs, read together every ``period_s`` while anyone follows one."""

    def __init__(self, store: Store, period_s: float = 1.0):
        self.store, self.period_s = store, period_s
        self.followers: dict[str, int] = {}
        self.latest: dict[str, Job] = {}
        #: set (and replaced by a fresh one) after each read; an Event, not a Condition: a
        #: stream cancelled while it waits holds no lock (``wait_for`` on ``Condition.wait``
        #: can leave the lock released under a cancelled ``async with``: "Lock is not acquired")
        self.tick = asyncio.Event()
        self._task: Optional[asyncio.Task] = None

    async def _poll(self) -> None:
        while self.followers:
            try:
                read = await run_in_threadpool(self.store.get_jobs, list(self.followers))
                # only the jobs still followed: a stream may have ended while the read ran
                self.latest.update({k: v for k, v in read.items() if k in self.followers})
            except Exception as e:  # noqa: BLE001 - the database is out of reach: the streams wait for the next read
                log.warning("reading the followed jobs failed: %s", e)
            tick, self.tick = self.tick, asyncio.Event()
            tick.set()
            await asyncio.sleep(self.period_s)
        self._task = None

    async def follow(self, job: Job, keepalive_s: float = 15.0) -> AsyncIterator[str]:
        """The event stream of ``job`` (as read by the route), to its end."""
        self.followers[job.id] = self.followers.get(job.id, 0) + 1
        self.latest.setdefault(job.id, job)
        if self._task is None or self._task.done():  # done: ended by a cancellation (shutdown)
            self._task = asyncio.create_task(self._poll())
        sent: Optional[dict] = None
        try:
            while True:
                now = self.latest.get(job.id, job)
                data = event_data(now)
                if data != sent:
                    sent = data
                    yield f"event: job\ndata: {json.dumps(data)}\n\n"
                if now.status.terminal:
                    yield f"event: end\ndata: {json.dumps({'id': job.id, 'status': now.status.value})}\n\n"
                    return
                try:  # asyncio.timeout, not wait_for: 3.11's wait_for can swallow a cancellation
                    async with asyncio.timeout(keepalive_s):  # that meets the tick (the stream lived on)
                        await self.tick.wait()
                except TimeoutError:
                    yield ": keep-alive\n\n"
        finally:
            self.followers[job.id] -= 1
            if not self.followers[job.id]:
                del self.followers[job.id]
                self.latest.pop(job.id, None)
