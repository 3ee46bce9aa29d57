"""Queue reliability with real processes: worker subprocesses (``modsynth worker``), the API
(``modsynth serve --workers 0``) and a real database; no part of the pipeline is faked."""
from __future__ import annotations

import os
import signal
import time
from collections import Counter
from pathlib import Path

import numpy as np

from modsynth.service.store import Store
from tests.service_harness import (MEDIUM_SPEC, PAPER_SPEC, TINY_SPEC, cluster_factory, db_url, pg_url,  # noqa: F401
                             wait_for, JOB_WAIT_S)

#: unreachable first TSL: every multi-start fails fast (~20 ms each here, progress after each),
#: so this runs for ~max_starts / 50 s (400 starts: ~7 s) and ends infeasible
# (1.40 m: within the reach bound of 2 joints, 1.41 m, so no precheck refuses it)
LONG_SPEC = {"name": "long", "task_locations": [{"position": [1.4, 0.0, 0.1]}, {"position": [0.3, 0.0, 0.3]}],
             "dof_candidates": [2], "max_starts": 400}
DONE = {"succeeded", "infeasible", "failed", "cancelled"}


def worker_pid(job: dict, store: Store) -> int:
    return int(store.get_job(job["id"]).worker_id.rsplit(":", 1)[1])


def kinds(store: Store, job_id: str) -> Counter:
    return Counter(e["kind"] for e in store.job_events(job_id))


def running_with_progress(c, job_id: str, timeout: float = 30) -> dict:
    """The job once it runs and has reported progress; fails at once if it ended first."""
    def seen() -> dict | None:
        j = c.job(job_id)
        assert j["status"] not in DONE, f"job {job_id} ended ({j['status']}) before it was seen running: too short"
        return j if j["status"] == "running" and j["progress"] > 0 else None
    return wait_for(seen, timeout, f"job {job_id} to run and report progress")


def test_two_workers_twenty_jobs_each_succeed_exactly_once(cluster_factory, db_url: str) -> None:  # noqa: F811
    c = cluster_factory(db_url)
    c.start_api()
    w = [c.start_worker(), c.start_worker()]
    ids = [c.submit({**TINY_SPEC, "seed": i})["job_id"] for i in range(20)]
    for i in ids:
        assert c.wait_status(i, DONE, JOB_WAIT_S)["status"] == "succeeded", c.logs()
    store = Store.open(db_url)
    try:
        for i in ids:
            job, ev = store.get_job(i), kinds(store, i)
            assert job.attempts == 1 and ev["claimed"] == 1 and ev["finished"] == 1, ev
            assert not [k for k in ev if k.startswith("stale_")], ev
            assert store.get_design(job.design_id).result["status"] == "succeeded"
        by_worker = Counter(store.get_job(i).worker_id for i in ids)
    finally:
        store.close()
    assert len(by_worker) == 2 and {f"{os.uname().nodename}:{p.pid}" for p in w} == set(by_worker)


def test_kill_9_mid_job_another_worker_reruns_it(cluster_factory, pg_url: str) -> None:  # noqa: F811
    c = cluster_factory(pg_url)
    c.start_api()
    c.start_worker(), c.start_worker()
    job = c.submit(MEDIUM_SPEC)
    job = running_with_progress(c, job["job_id"])
    store = Store.open(pg_url)
    try:
        victim = worker_pid(job, store)
        os.kill(victim, signal.SIGKILL)
        done = c.wait_status(job["id"], DONE, JOB_WAIT_S)
        assert done["status"] == "succeeded" and done["attempts"] == 2, (done, c.logs())
        ev = store.job_events(job["id"])
        requeue = [e for e in ev if e["kind"] == "requeued"]
        assert len(requeue) == 1 and "lease expired" in requeue[0]["detail"]
        assert [e["attempt"] for e in ev if e["kind"] == "finished"] == [2]
        assert worker_pid(done, store) != victim
    finally:
        store.close()


def test_stale_worker_late_write_is_rejected(cluster_factory, tmp_path: Path) -> None:  # noqa: F811
    url = f"sqlite:///{tmp_path / 'stale.db'}"
    c = cluster_factory(url)
    c.start_api()
    c.start_worker(), c.start_worker()
    job = running_with_progress(c, c.submit(MEDIUM_SPEC)["job_id"])
    store = Store.open(url)
    try:
        frozen = worker_pid(job, store)
        os.kill(frozen, signal.SIGSTOP)  # alive but silent: its lease runs out
        wait_for(lambda: c.job(job["id"])["attempts"] == 2, 30, "the other worker to take over")
        os.kill(frozen, signal.SIGCONT)  # wakes up believing it still holds attempt 1
        stale = wait_for(lambda: [k for k in kinds(store, job["id"]) if k.startswith("stale_")], 30,
                         "the resumed worker's write to be rejected")
        done = c.wait_status(job["id"], DONE, JOB_WAIT_S)
        assert done["status"] == "succeeded" and done["attempts"] == 2, c.logs()
        finished = [e for e in store.job_events(job["id"]) if e["kind"] == "finished"]
        assert [e["attempt"] for e in finished] == [2], stale
        assert all(e["attempt"] == 1 for e in store.job_events(job["id"]) if e["kind"].startswith("stale_"))
    finally:
        store.close()


def test_cancel_a_queued_and_a_running_job(cluster_factory, tmp_path: Path) -> None:  # noqa: F811
    c = cluster_factory(f"sqlite:///{tmp_path / 'cancel.db'}")
    c.start_api()
    worker = c.start_worker()
    running = running_with_progress(c, c.submit(LONG_SPEC)["job_id"])
    queued = c.submit(TINY_SPEC)  # one worker, busy: this one waits
    r = c.http.post(queued["links"]["cancel"])
    assert r.json()["status"] == "cancelled" and r.json()["attempts"] == 0
    t0 = time.monotonic()
    r = c.http.post(f"/jobs/{running['id']}/cancel")
    assert r.json()["status"] == "running" and r.json()["cancel_requested"]
    done = c.wait_status(running["id"], DONE, 10)
    assert done["status"] == "cancelled" and time.monotonic() - t0 < 5, done
    time.sleep(1)  # the worker lives on and never runs the cancelled queued job
    assert worker.poll() is None and c.job(queued["job_id"])["attempts"] == 0


def test_cancel_interrupts_a_stage_between_its_progress_reports(cluster_factory, tmp_path: Path) -> None:  # noqa: F811
    """One start of an 8-DoF arm on 50 full poses runs ~10 s without a progress report:
    the worker interrupts it rather than waiting for the next report."""
    c = cluster_factory(f"sqlite:///{tmp_path / 'interrupt.db'}")
    c.start_api()
    c.start_worker()
    rng = np.random.default_rng(0)
    tls = [{"position": (rng.normal(size=3) * 0.3 + [0.4, 0, 0.4]).tolist(),
            "orientation_rpy": rng.uniform(-3, 3, 3).tolist()} for _ in range(50)]
    job = c.submit({"task_locations": tls, "dof_candidates": [8], "max_starts": 3})
    wait_for(lambda: c.job(job["job_id"])["stage"] == "search", 30, "the search stage to start")
    t0 = time.monotonic()
    c.http.post(job["links"]["cancel"])
    done = c.wait_status(job["job_id"], DONE, 10)
    assert done["status"] == "cancelled" and time.monotonic() - t0 < 3, done
    assert "interrupted mid-stage" in done["error"], done


def test_sigterm_lets_a_running_job_finish_within_grace(cluster_factory, tmp_path: Path) -> None:  # noqa: F811
    c = cluster_factory(f"sqlite:///{tmp_path / 'term.db'}", MODSYNTH_GRACE_S="60")
    c.start_api()
    worker = c.start_worker()
    job = running_with_progress(c, c.submit({**LONG_SPEC, "max_starts": 200})["job_id"])
    signalled = time.time()
    worker.send_signal(signal.SIGTERM)
    assert worker.wait(timeout=60) == 0
    done = c.job(job["id"])
    assert done["status"] == "infeasible" and done["attempts"] == 1  # ran to its natural end
    assert done["finished_at"] > time.strftime("%Y-%m-%dT%H:%M:%S", time.gmtime(signalled))


def test_sigterm_past_grace_hands_the_job_back(cluster_factory, tmp_path: Path) -> None:  # noqa: F811
    c = cluster_factory(f"sqlite:///{tmp_path / 'handback.db'}", MODSYNTH_GRACE_S="0.5")
    c.start_api()
    worker = c.start_worker()
    job = running_with_progress(c, c.submit(LONG_SPEC)["job_id"])
    worker.send_signal(signal.SIGTERM)
    assert worker.wait(timeout=15) == 0
    back = c.job(job["id"])
    # a hand-back spends no attempt (issue 11 item 5)
    assert back["status"] == "queued" and back["attempts"] == 0 and "handed back on shutdown" in back["error"]
    c.start_worker()
    again = running_with_progress(c, job["id"])
    assert again["attempts"] == 1
    c.http.post(f"/jobs/{job['id']}/cancel")
    assert c.wait_status(job["id"], DONE, 10)["status"] == "cancelled"


def test_restarting_the_api_while_jobs_run_loses_nothing(cluster_factory, tmp_path: Path) -> None:  # noqa: F811
    c = cluster_factory(f"sqlite:///{tmp_path / 'restart.db'}")
    c.start_api()
    c.start_worker(), c.start_worker()
    specs = [{**MEDIUM_SPEC, "max_starts": 40}] * 3 + [TINY_SPEC] * 3
    accepted = [c.submit(s, key=f"k{i}") for i, s in enumerate(specs)]
    c.stop_api()
    time.sleep(1.0)  # the workers carry on with the API down
    c.start_api()
    replay = c.submit(specs[0], key="k0")  # a client retrying its POST gets the same design
    assert replay["id"] == accepted[0]["id"]
    for a in accepted:
        assert c.wait_status(a["job_id"], DONE, JOB_WAIT_S)["status"] == "succeeded", c.logs()
    page = c.http.get("/designs?limit=100").json()
    assert page["total"] == 6 and {d["id"] for d in page["items"]} == {a["id"] for a in accepted}


def test_restarting_the_embedded_serve_hands_jobs_back_and_loses_nothing(cluster_factory, tmp_path: Path) -> None:  # noqa: F811
    url = f"sqlite:///{tmp_path / 'embedded.db'}"
    c = cluster_factory(url, MODSYNTH_GRACE_S="0.5")
    c.start_api(workers=2)
    accepted = [c.submit(s) for s in (MEDIUM_SPEC, TINY_SPEC, TINY_SPEC)]
    running_with_progress(c, accepted[0]["job_id"])
    c.stop_api()  # SIGTERM: the API stops, its workers hand their running jobs back
    assert c.api.returncode == 0
    assert c.job_offline(url, accepted[0]["job_id"]).status.value == "queued"
    c.start_api(workers=2)
    for a in accepted:
        assert c.wait_status(a["job_id"], DONE, JOB_WAIT_S)["status"] == "succeeded", c.logs()
    store = Store.open(url)
    try:
        ev = [kinds(store, a["job_id"]) for a in accepted]
    finally:
        store.close()
    assert ev[0]["requeued"] == 1 and all(e["finished"] == 1 for e in ev), ev
    assert c.job(accepted[0]["job_id"])["attempts"] == 1  # the hand-back spent no attempt
