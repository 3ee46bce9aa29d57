"""The job feed behind ``GET /jobs/{id}/events`` (:class:`service.events.JobFeed`) under
cancellation: streams that are cancelled while they wait (clients gone, or the server's
shutdown after its grace) end at once and leave no follower behind, and a stream whose
client stopped reading holds up no other stream.  The store is an in-memory stand-in with
``get_jobs``: what is checked here is the feed's asyncio logic, not the database."""
from __future__ import annotations

import asyncio
import dataclasses

from modsynth.service.events import JobFeed
from modsynth.service.jobs import Job, JobStatus


def _job(job_id: str, status: JobStatus = JobStatus.running, progress: float = 0.0) -> Job:
    return Job(id=job_id, design_id="d", status=status, stage="search", progress=progress, attempts=1,
               max_attempts=3, error=None, created_at=0.0, started_at=0.0, finished_at=None, not_before=0.0,
               lease_token=None, lease_expires_at=None, worker_id=None, cancel_requested=False)


class Jobs:
    """``get_jobs`` over a dict that the test changes."""

    def __init__(self, jobs: dict[str, Job]):
        self.jobs = jobs

    def get_jobs(self, ids: list[str]) -> dict[str, Job]:
        return {i: self.jobs[i] for i in ids if i in self.jobs}


async def _consume(feed: JobFeed, job: Job, events: list[str], stall_after: int = 0) -> None:
    async for chunk in feed.follow(job, keepalive_s=0.02):
        events.append(chunk)
        if stall_after and len(events) >= stall_after:
            await asyncio.sleep(3600)  # a client that stopped reading: its generator stays suspended


def test_cancelled_streams_end_at_once_and_a_stalled_one_blocks_no_other() -> None:
    async def run() -> None:
        jobs = Jobs({f"j{k}": _job(f"j{k}") for k in range(20)})
        feed = JobFeed(jobs, period_s=0.01)
        seen = {f"j{k}": [] for k in range(20)}
        stalled = asyncio.create_task(_consume(feed, jobs.jobs["j0"], seen["j0"], stall_after=2))
        tasks = [asyncio.create_task(_consume(feed, jobs.jobs[j], seen[j])) for j in list(seen)[1:]]
        await asyncio.sleep(0.3)
        # progress reaches every stream but the stalled one's
        jobs.jobs.update({j: dataclasses.replace(jobs.jobs[j], progress=0.5) for j in seen})
        await asyncio.sleep(0.3)
        assert all(any('"progress": 0.5' in e for e in seen[j]) for j in list(seen)[1:])
        for t in [stalled, *tasks]:  # the server's shutdown, or every client gone
            t.cancel()
        done, pending = await asyncio.wait([stalled, *tasks], timeout=1.0)
        assert not pending, f"{len(pending)} streams did not end within 1 s of their cancellation"
        assert all(t.cancelled() for t in done), [t.exception() for t in done if not t.cancelled()]
        assert feed.followers == {} and feed.latest == {}
        await asyncio.sleep(0.05)
        assert feed._task is None or feed._task.done()  # the poller stops with its last follower

    asyncio.run(run())


def test_a_stream_ends_with_its_job_and_a_new_follower_restarts_the_poller() -> None:
    async def run() -> None:
        jobs = Jobs({"a": _job("a")})
        feed = JobFeed(jobs, period_s=0.01)
        first: list[str] = []
        task = asyncio.create_task(_consume(feed, jobs.jobs["a"], first))
        await asyncio.sleep(0.1)
        jobs.jobs["a"] = dataclasses.replace(jobs.jobs["a"], status=JobStatus.succeeded, progress=1.0)
        await asyncio.wait_for(task, 1.0)
        assert first[0].startswith("event: job") and first[-1].startswith("event: end")
        assert '"status": "succeeded"' in first[-1] and feed.followers == {}
        jobs.jobs["b"] = _job("b")
        second: list[str] = []
        task = asyncio.create_task(_consume(feed, jobs.jobs["b"], second))
        await asyncio.sleep(0.1)
        jobs.jobs["b"] = dataclasses.replace(jobs.jobs["b"], status=JobStatus.cancelled)
        await asyncio.wait_for(task, 1.0)
        assert second[-1].startswith("event: end") and '"cancelled"' in second[-1]

    asyncio.run(run())
