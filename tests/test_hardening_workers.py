"""Issue 11 items 1, 2, 5 and 8: a job cannot kill its worker, ``serve`` supervises its
workers and reaps leases, hand-backs spend no attempt, failed claims back off.

Real forks, real signals, a real address-space limit, real ``modsynth serve`` processes."""
from __future__ import annotations

import ctypes
import logging
import os
import signal
import threading
import time
from dataclasses import replace
from pathlib import Path

import pytest
from sqlalchemy import create_engine

from modsynth.service.retry import (Action, AttemptCrashed, AttemptOutOfMemory, AttemptTimedOut, HandedBack, LeaseExpired,
                           decide)
from modsynth.service.store import Store
from tests.service_harness import (PAPER_SPEC, TINY_SPEC, cluster_factory, db_url, pid_alive,  # noqa: F401
                                   wait_for, JOB_WAIT_S)
from modsynth.worker.attempt import AttemptStopped, run_attempt
from modsynth.worker.runner import CLAIM_BACKOFF_CAP_S, Worker, claim_backoff
from modsynth.worker.serve import Supervisor

DONE = {"succeeded", "infeasible", "failed", "cancelled"}
#: runs ~8 s (every start of the unreachable first TSL fails, progress after each): time to signal it
# (1.40 m: within the reach bound of 2 joints, 1.41 m, so no precheck refuses it)
LONG_SPEC = {"name": "long", "task_locations": [{"position": [1.4, 0.0, 0.1]}, {"position": [0.3, 0.0, 0.3]}],
             "dof_candidates": [2], "max_starts": 400}


def _segfault(_progress) -> None:
    ctypes.string_at(0)  # reads address 0: SIGSEGV in the child


def _hog(_progress) -> bytes:
    return b"x" * (2 * 2**30)  # 2 GiB


def test_a_segfault_fails_the_attempt_and_not_the_process() -> None:
    with pytest.raises(AttemptCrashed) as e:
        run_attempt(_segfault, lambda *a: None, lambda: False, memory_mb=None)
    assert e.value.how == "SIGSEGV" and "the engine crashed (SIGSEGV)" in str(e.value)


def test_the_memory_limit_fails_the_attempt_as_out_of_memory() -> None:
    with pytest.raises(AttemptOutOfMemory, match="memory limit of 300 MiB"):
        run_attempt(_hog, lambda *a: None, lambda: False, memory_mb=300)


def test_progress_and_answer_come_back_and_stop_kills_the_child() -> None:
    seen: list[tuple] = []

    def work(progress):
        progress("search", 0.5, "half")
        return {"pid": os.getpid()}

    out = run_attempt(work, lambda *a: seen.append(a), lambda: False, memory_mb=1024)
    assert seen == [("search", 0.5, "half")] and out["pid"] != os.getpid()
    t0 = time.monotonic()
    with pytest.raises(AttemptStopped):
        run_attempt(lambda _p: time.sleep(60), lambda *a: None, lambda: time.monotonic() - t0 > 0.3, memory_mb=None)
    assert time.monotonic() - t0 < 5


def test_the_wall_clock_backstop_kills_an_attempt_that_overruns() -> None:
    t0 = time.monotonic()
    with pytest.raises(AttemptTimedOut, match="hard wall-clock limit of 0.3 s"):
        run_attempt(lambda _p: time.sleep(60), lambda *a: None, lambda: False, memory_mb=None, wall_s=0.3)
    assert time.monotonic() - t0 < 5


def test_a_job_past_its_time_limit_and_grace_fails_and_the_worker_goes_on(db_url: str) -> None:  # noqa: F811
    """Issue 11 item 4's backstop, through a real worker, store and forked attempt: with a
    grace of 0.01 s past a 0.05 s ``time_limit_s`` the attempt is killed mid-run, the job
    fails at once (not retried) naming the limit, and the worker takes the next job."""
    from modsynth.service.settings import Settings

    store = Store.open(db_url)
    try:
        spec = {**TINY_SPEC, "time_limit_s": 0.05}
        d, _ = store.create_design(spec, max_attempts=3)
        worker = Worker(store, Settings(database_url=db_url, poll_s=0.1, lease_s=30, heartbeat_s=0.3, attempt_grace_s=0.01))
        worker.run_job(store.claim(worker.id, 30))
        job = store.get_job(d.job.id)
        assert job.status.value == "failed" and job.attempts == 1, job
        assert "hard wall-clock limit of 0.06 s" in job.error and "MODSYNTH_ATTEMPT_GRACE_S" in job.error
        d2, _ = store.create_design(TINY_SPEC, max_attempts=3)
        worker.settings = Settings(database_url=db_url, poll_s=0.1, lease_s=30, heartbeat_s=0.3)
        worker.run_job(store.claim(worker.id, 30))
        assert store.get_job(d2.job.id).status.value in ("succeeded", "infeasible")
    finally:
        store.close()


def test_the_same_crash_twice_fails_the_job_and_memory_is_not_retried() -> None:
    from tests.test_service_retry import JOB

    first = decide(AttemptCrashed("SIGSEGV"), JOB)
    assert first.action is Action.requeue
    second = decide(AttemptCrashed("SIGSEGV"), replace(JOB, attempts=2, error=first.reason))
    assert second.action is Action.fail and "deterministic" in second.reason
    other = decide(AttemptCrashed("SIGKILL"), replace(JOB, attempts=2, error=first.reason))
    assert other.action is Action.requeue  # a different crash may be the machine's
    oom = decide(AttemptOutOfMemory("the attempt needed more than its memory limit of 300 MiB"), JOB)
    assert oom.action is Action.fail and "memory limit" in oom.reason
    late = decide(AttemptTimedOut("the attempt ran past its hard wall-clock limit of 9 s"), JOB)
    assert late.action is Action.fail and "wall-clock limit" in late.reason


def test_hand_backs_spend_no_attempt_and_attempts_never_exceed_the_limit(db_url: str) -> None:  # noqa: F811
    store = Store.open(db_url)
    try:
        d, _ = store.create_design(TINY_SPEC, max_attempts=3)
        for _ in range(3):  # three SIGTERMs past grace
            job = store.claim("w", 30)
            assert job.attempts == 1
            store.end_attempt(job, HandedBack("worker w stopped after its grace period"))
        back = store.get_job(d.job.id)
        assert back.status.value == "queued" and back.attempts == 0 and "handed back on shutdown" in back.error
        for n in (1, 2, 3):  # then kill -9 every time
            job = store.claim("w", 30)
            assert job.attempts == n <= job.max_attempts
            store.end_attempt(job, LeaseExpired("no heartbeat"))
        end = store.get_job(d.job.id)
        assert end.status.value == "failed" and "gave up after 3 of 3 attempts" in end.error
    finally:
        store.close()


def test_expired_leases_are_reaped_with_no_worker_alive(db_url: str) -> None:  # noqa: F811
    store = Store.open(db_url)
    try:
        d, _ = store.create_design(TINY_SPEC, max_attempts=3)
        store.claim("gone", 0.01)  # the worker then dies: nobody renews or reaps
        time.sleep(0.05)
        sup = Supervisor(0, store.reap_expired)
        sup.check()
        job = store.get_job(d.job.id)
        assert job.status.value == "queued" and "lease expired" in job.error
        assert store.reap_expired() == 0
    finally:
        store.close()


def test_failed_claims_back_off(caplog: pytest.LogCaptureFixture) -> None:
    from modsynth.service.settings import Settings

    assert [claim_backoff(n, 0.1) for n in (0, 1, 2, 3)] == [0.1, 0.2, 0.4, 0.8]
    assert claim_backoff(50, 0.1) == CLAIM_BACKOFF_CAP_S
    broken = Store(create_engine("sqlite:////nonexistent-dir/modsynth.db"))  # every claim fails
    worker = Worker(broken, Settings(poll_s=0.1, lease_s=3, heartbeat_s=0.3))
    with caplog.at_level(logging.WARNING, logger="modsynth.worker"):
        t = threading.Thread(target=worker.run)
        t.start()
        time.sleep(2.0)
        worker.request_stop()
        t.join(timeout=40)
    failed = [r for r in caplog.records if "claim failed" in r.getMessage()]
    assert 2 <= len(failed) <= 5, [r.getMessage() for r in failed]  # 20 at a fixed 0.1 s


def _children(pid: int) -> list[int]:
    """Child pids of ``pid`` (of any of its threads: serve's supervisor thread spawns too)."""
    out: list[int] = []
    for task in Path(f"/proc/{pid}/task").glob("*"):
        try:
            out += [int(x) for x in (task / "children").read_text().split()]
        except FileNotFoundError:
            pass
    return out


def _workers_of(api_pid: int) -> list[int]:
    return [p for p in _children(api_pid) if "modsynth.worker.cli" in Path(f"/proc/{p}/cmdline").read_text()]


def test_an_engine_crash_under_serve_leaves_both_workers_alive(cluster_factory, tmp_path: Path) -> None:  # noqa: F811
    """SIGSEGV of the engine process of a job, twice: the job fails saying so, the workers
    live on, and a paper-case job submitted after it succeeds.  (The issue's poison, a
    mesh vertex at 1e200, is now refused at the door: tests/test_hardening_ranges.py.)"""
    url = f"sqlite:///{tmp_path / 'crash.db'}"
    c = cluster_factory(url, MODSYNTH_MAX_ATTEMPTS="3")
    c.start_api(workers=2)
    workers = wait_for(lambda: len(w := _workers_of(c.api.pid)) == 2 and w, 20, "two workers")
    job = c.submit(LONG_SPEC)["job_id"]
    for attempt in (1, 2):
        j = wait_for(lambda: (j := c.job(job))["status"] == "running" and j["attempts"] == attempt
                     and j["progress"] > 0 and j, 60, f"attempt {attempt} to run")
        owner = int(c.job_offline(url, job).worker_id.rsplit(":", 1)[1])
        engine = wait_for(lambda: _children(owner), 10, "the attempt's engine process")
        os.kill(engine[0], signal.SIGSEGV)
        if attempt == 1:
            wait_for(lambda: c.job(job)["status"] == "queued" or c.job(job)["attempts"] > 1, 20, "the requeue")
    done = c.wait_status(job, DONE, 30)
    assert done["status"] == "failed" and "crashed (SIGSEGV)" in done["error"], done
    assert "deterministic" in done["error"] and done["attempts"] == 2
    assert all(pid_alive(w) for w in workers) and sorted(_workers_of(c.api.pid)) == sorted(workers)
    after = c.submit(PAPER_SPEC)
    assert c.wait_status(after["job_id"], DONE, JOB_WAIT_S)["status"] == "succeeded", c.logs()


def test_serve_replaces_workers_killed_by_sigkill(cluster_factory, tmp_path: Path) -> None:  # noqa: F811
    c = cluster_factory(f"sqlite:///{tmp_path / 'supervise.db'}")
    c.start_api(workers=2)
    first = wait_for(lambda: len(w := _workers_of(c.api.pid)) == 2 and w, 20, "two workers")
    for pid in first:
        os.kill(pid, signal.SIGKILL)
    wait_for(lambda: not any(pid_alive(p) for p in first), 10, "the workers to die")
    job = c.submit(TINY_SPEC)  # queued while no worker is alive
    new = wait_for(lambda: len(w := _workers_of(c.api.pid)) == 2 and not set(w) & set(first) and w, 30,
                   "two new workers")
    assert c.wait_status(job["job_id"], DONE, 60)["status"] == "succeeded", c.logs()
    assert all(pid_alive(p) for p in new)
    assert "restarting it in" in (tmp_path / "api.log").read_text()
