"""The queue against real databases (a SQLite file and PostgreSQL): leases, fencing, cancel."""
from __future__ import annotations

import threading
import time
from collections import Counter

import pytest

from modsynth.service.jobs import JobStatus
from modsynth.service.retry import Action, HandedBack
from modsynth.service.store import Store
from tests.service_harness import TINY_SPEC, db_url, pg_url  # noqa: F401  (fixtures)

RESULT = {"status": "succeeded", "dof": 2}


@pytest.fixture
def store(db_url: str):  # noqa: F811
    s = Store.open(db_url)
    yield s
    s.close()


def kinds(store: Store, job_id: str) -> list[str]:
    return [e["kind"] for e in store.job_events(job_id)]


def test_claim_leases_the_oldest_job_once(store: Store) -> None:
    first, _ = store.create_design(TINY_SPEC, 3)
    second, _ = store.create_design(TINY_SPEC, 3)
    a = store.claim("a", 30)
    b = store.claim("b", 30)
    assert (a.id, b.id) == (first.job.id, second.job.id)
    assert a.status is JobStatus.running and a.attempts == 1 and a.lease_token != b.lease_token
    assert store.claim("c", 30) is None


def test_stale_worker_late_write_is_rejected(store: Store) -> None:
    d, _ = store.create_design(TINY_SPEC, 3)
    old = store.claim("old", 0.05)
    time.sleep(0.1)  # old's lease runs out
    new = store.claim("new", 30)  # reaps the expired lease, re-queues and re-claims
    assert new.id == old.id and new.attempts == 2
    assert store.heartbeat(old, "synthesis", 0.5, 30).held is False
    assert store.finish(old, RESULT, {"robot.urdf": "<old/>"}) is None
    assert store.cancelled(old, "late") is False and store.end_attempt(old, OSError("disk I/O")) is None
    assert store.heartbeat(new, "synthesis", 0.5, 30).held is True
    assert store.finish(new, RESULT, {"robot.urdf": "<new/>"}) == "succeeded"
    assert store.get_artifact(d.id, "robot.urdf") == "<new/>"
    job = store.get_job(d.job.id)
    assert job.status is JobStatus.succeeded and job.attempts == 2 and job.progress == 1.0
    assert kinds(store, job.id).count("finished") == 1
    assert {"stale_heartbeat_rejected", "stale_finished_rejected", "stale_cancelled_rejected",
            "stale_requeued_rejected"} <= set(kinds(store, job.id))


def test_a_cancel_that_comes_before_the_final_write_wins(store: Store) -> None:
    """The user asked while the attempt ran; it finished before its heartbeat saw the flag:
    the job ends cancelled, with no result or artifacts (what the cancel promised)."""
    d, _ = store.create_design(TINY_SPEC, 3)
    job = store.claim("w", 30)
    assert store.request_cancel(job.id).cancel_requested
    assert store.finish(job, RESULT, {"robot.urdf": "<late/>"}) == "cancelled"
    done = store.get_job(job.id)
    assert done.status is JobStatus.cancelled and done.finished_at and "result was discarded" in done.error
    assert store.get_design(d.id).result is None and store.get_artifact(d.id, "robot.urdf") is None
    assert kinds(store, job.id)[-2:] == ["cancel_requested", "cancelled"]


@pytest.mark.parametrize("exc", [HandedBack("SIGTERM past the grace"), OSError("disk I/O")])
def test_a_job_cancelled_while_it_ran_is_not_requeued(store: Store, exc: BaseException) -> None:
    """An attempt handed back on shutdown, or ended by a retryable error, after the user asked
    to cancel: the job ends cancelled, not queued for another run."""
    store.create_design(TINY_SPEC, 3)
    job = store.claim("w", 30)
    store.request_cancel(job.id)
    d = store.end_attempt(job, exc)
    assert d.action is Action.cancel and "instead of" in d.reason
    done = store.get_job(job.id)
    assert done.status is JobStatus.cancelled and done.finished_at and "cancelled by request" in done.error
    assert store.claim("w2", 30) is None and kinds(store, job.id)[-1] == "cancelled"


def test_lease_expiry_past_max_attempts_fails_with_the_reason(store: Store) -> None:
    d, _ = store.create_design(TINY_SPEC, 2)
    for _ in range(2):
        store.claim("w", 0.01)
        time.sleep(0.03)
    assert store.claim("w", 30) is None  # reaps attempt 2 of 2: failed, nothing to claim
    job = store.get_job(d.job.id)
    assert job.status is JobStatus.failed and job.attempts == 2
    assert "gave up after 2 of 2 attempts" in job.error and "lease expired" in job.error


def test_cancel_queued_now_and_running_via_the_heartbeat(store: Store) -> None:
    queued, _ = store.create_design(TINY_SPEC, 3)
    running, _ = store.create_design(TINY_SPEC, 3)
    assert store.request_cancel(queued.job.id).status is JobStatus.cancelled
    job = store.claim("w", 30)
    assert job.id == running.job.id  # the cancelled job is never claimed
    flagged = store.request_cancel(job.id)
    assert flagged.status is JobStatus.running and flagged.cancel_requested
    assert store.heartbeat(job, "synthesis", 0.2, 30).cancel_requested is True
    assert store.cancelled(job, "by request") is True
    assert store.get_job(job.id).status is JobStatus.cancelled
    assert store.request_cancel("nope") is None


def test_hand_back_requeues_without_delay(store: Store) -> None:
    store.create_design(TINY_SPEC, 1)
    job = store.claim("w", 30)
    assert store.end_attempt(job, HandedBack("SIGTERM")).action.value == "requeue"
    again = store.claim("w2", 30)
    assert again.id == job.id and again.attempts == 1  # the hand-back spent no attempt


def test_idempotency_key_returns_the_same_design(store: Store) -> None:
    a, created_a = store.create_design(TINY_SPEC, 3, "key-1")
    b, created_b = store.create_design(TINY_SPEC, 3, "key-1")
    assert created_a and not created_b and a.id == b.id
    assert store.list_designs(10, 0)[1] == 1


def test_concurrent_claims_take_each_job_exactly_once(store: Store) -> None:
    ids = {store.create_design(TINY_SPEC, 3)[0].job.id for _ in range(20)}
    got: list[str] = []
    lock = threading.Lock()

    def drain(name: str) -> None:
        while (job := store.claim(name, 30)) is not None:
            assert store.finish(job, RESULT, {"robot.urdf": job.id})
            with lock:
                got.append(job.id)

    threads = [threading.Thread(target=drain, args=(f"t{i}",)) for i in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert Counter(got) == Counter(ids)


def test_concurrent_startups_create_the_schema_once(db_url: str) -> None:  # noqa: F811
    errors: list[BaseException] = []

    def open_close() -> None:
        try:
            Store.open(db_url).close()
        except BaseException as e:  # noqa: BLE001 - reported below
            errors.append(e)

    threads = [threading.Thread(target=open_close) for _ in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == []


def test_leases_run_on_the_database_clock_on_postgresql(pg_url: str, monkeypatch) -> None:  # noqa: F811
    """Hosts with skewed clocks share one PostgreSQL queue: a worker whose clock is an hour
    behind must not write a lease that the others see as long expired, nor one whose
    clock is ahead a lease that never expires.  (The PostgreSQL here runs on this machine,
    so its clock is ``time.time()``.)"""
    store = Store.open(pg_url)
    try:
        d, _ = store.create_design(TINY_SPEC, 3)
        real = time.time
        monkeypatch.setattr("modsynth.service.queue.host_clock", lambda: real() - 3600.0)  # this host is behind
        held = store.claim("behind", 30)
        assert store.heartbeat(held, "synthesis", 0.5, 30).held
        monkeypatch.setattr("modsynth.service.queue.host_clock", lambda: real() + 3600.0)  # another host, ahead
        assert store.claim("ahead", 30) is None  # the lease holds: nothing to reap or claim
        assert store.get_job(d.job.id).worker_id == "behind"
        lease_left = store.get_job(d.job.id).lease_expires_at - real()
        assert 25 < lease_left <= 31, lease_left  # on the one (server = real) clock
    finally:
        store.close()


def test_sqlite_leases_run_on_the_host_clock(tmp_path, monkeypatch) -> None:
    """The counterpart: on SQLite (one machine) the host clock is the queue's clock."""
    store = Store.open(f"sqlite:///{tmp_path / 'clock.db'}")
    try:
        d, _ = store.create_design(TINY_SPEC, 3)
        later = time.time() + 3600.0  # this host's clock, stopped an hour ahead
        monkeypatch.setattr("modsynth.service.queue.host_clock", lambda: later)
        held = store.claim("w", 30)
        assert held is not None and store.get_job(d.job.id).lease_expires_at == later + 30
    finally:
        store.close()


def test_an_expired_idempotency_key_is_a_new_request(store: Store) -> None:
    """A key replays its design while fresh; once older than the TTL (on the queue's
    clock) it is released, and the old design keeps everything but the key."""
    first, created = store.create_design(TINY_SPEC, 3, "k-ttl", key_ttl_s=3600.0)
    assert created
    again, created = store.create_design(TINY_SPEC, 3, "k-ttl", key_ttl_s=3600.0)
    assert not created and again.id == first.id
    time.sleep(0.3)
    fresh, created = store.create_design(TINY_SPEC, 3, "k-ttl", key_ttl_s=0.2)
    assert created and fresh.id != first.id
    assert store.get_design(first.id) is not None
    replay, created = store.create_design(TINY_SPEC, 3, "k-ttl", key_ttl_s=3600.0)
    assert not created and replay.id == fresh.id
