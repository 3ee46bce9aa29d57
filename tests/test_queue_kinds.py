"""The planning and mapping job kinds share the queue's leases, retries, cancel and progress:
cancel, kill -9 and a hand-back retry with real worker processes, as for design jobs
(tests/test_queue_processes.py)."""
from __future__ import annotations

import os
import signal
import time
from pathlib import Path

from modsynth.engine.spec import TaskSpec
from modsynth.service.store import Store
from tests.service_harness import SMALL_SPEC, cluster_factory, pg_url, wait_for, JOB_WAIT_S  # noqa: F401
from tests.test_e2e_revisions import HEAVY_ONLY, _dh, fk_targets
from tests.test_queue_processes import DONE, kinds, running_with_progress, worker_pid

N_TARGETS = 10  # a planning job of several seconds: IK per TSL, 9 segments


def small_design(c) -> dict:
    accepted = c.submit(SMALL_SPEC)
    assert c.wait_status(accepted["job_id"], DONE, JOB_WAIT_S)["status"] == "succeeded", c.logs()
    return c.http.get(f"/designs/{accepted['id']}").json()


def submit_plan(c, design: dict) -> dict:
    targets, _ = fk_targets(_dh(design["result"]["as_built"]["dh"]), TaskSpec.model_validate(SMALL_SPEC), N_TARGETS)
    r = c.http.post(f"/designs/{design['id']}/plans", json={"task_locations": targets})
    assert r.status_code == 202, r.text
    return r.json()


def submit_mapping(c, design: dict) -> dict:
    r = c.http.post(f"/designs/{design['id']}/mappings", json={"catalog": HEAVY_ONLY})
    assert r.status_code == 202, r.text
    return r.json()


def each_once_running(c, accepted: list[dict], act) -> list[dict]:
    """``act(job)`` on each job as soon as it runs with progress (the short mapping first)."""
    out = []
    for a in accepted:
        out.append(running_with_progress(c, a["job_id"]))
        act(out[-1])
    return out


def test_cancel_running_and_queued_jobs_of_the_new_kinds(cluster_factory, tmp_path: Path) -> None:  # noqa: F811
    c = cluster_factory(f"sqlite:///{tmp_path / 'cancel.db'}")
    c.start_api()
    c.start_worker(), c.start_worker()
    design = small_design(c)
    mapping, plan = submit_mapping(c, design), submit_plan(c, design)
    queued = submit_mapping(c, design)  # both workers are busy: this one waits
    t0 = {}

    def cancel(j: dict) -> None:
        t0[j["id"]] = time.monotonic()
        assert c.http.post(f"/jobs/{j['id']}/cancel").json()["cancel_requested"]
    running = each_once_running(c, [mapping], cancel)
    # at once, before the worker that stops the running mapping (within a heartbeat) is free
    r = c.http.post(queued["links"]["cancel"]).json()
    assert r["status"] == "cancelled" and r["attempts"] == 0 and r["kind"] == "mapping", r
    running += each_once_running(c, [plan], cancel)
    assert [j["kind"] for j in running] == ["mapping", "planning"]
    done = [c.wait_status(j["id"], DONE, 10) for j in running]
    assert [d["status"] for d in done] == ["cancelled", "cancelled"], done
    assert all(d["finished_at"] and time.monotonic() - t0[d["id"]] < 10 for d in done)
    store = Store.open(c.env["MODSYNTH_DATABASE_URL"])
    try:
        assert all(kinds(store, d["id"])["finished"] == 0 and kinds(store, d["id"])["cancelled"] == 1 for d in done)
    finally:
        store.close()
    assert c.http.get(f"/plans/{plan['id']}").json()["result"] is None
    assert c.http.get(f"/designs/{mapping['id']}").json()["result"] is None
    time.sleep(1)  # the workers live on and never run the cancelled queued job
    assert all(w.poll() is None for w in c.workers) and c.job(queued["job_id"])["attempts"] == 0


def test_kill_9_mid_job_the_new_kinds_are_rerun(cluster_factory, pg_url: str) -> None:  # noqa: F811
    c = cluster_factory(pg_url)
    c.start_api()
    c.start_worker(), c.start_worker()
    design = small_design(c)
    mapping, plan = submit_mapping(c, design), submit_plan(c, design)
    store = Store.open(pg_url)
    try:
        victims = set()

        def kill(j: dict) -> None:
            victims.add(worker_pid(j, store))
            os.kill(worker_pid(j, store), signal.SIGKILL)
        running = each_once_running(c, [mapping, plan], kill)
        assert len(victims) == 2
        c.start_worker(), c.start_worker()
        done = [c.wait_status(j["id"], DONE, JOB_WAIT_S) for j in running]
        assert [(d["kind"], d["status"], d["attempts"]) for d in done] == \
            [("mapping", "succeeded", 2), ("planning", "succeeded", 2)], (done, c.logs())
        for d in done:
            ev = store.job_events(d["id"])
            requeue = [e for e in ev if e["kind"] == "requeued"]
            assert len(requeue) == 1 and "lease expired" in requeue[0]["detail"]
            assert [e["attempt"] for e in ev if e["kind"] == "finished"] == [2]
            assert worker_pid(d, store) not in victims
    finally:
        store.close()
    assert c.http.get(f"/plans/{plan['id']}").json()["status"] == "succeeded"
    assert c.http.get(f"/designs/{mapping['id']}").json()["result"]["modules"]["selected"] == "HH"


def test_sigterm_past_grace_hands_new_kinds_back_and_a_worker_retries_them(cluster_factory, tmp_path: Path) -> None:  # noqa: F811
    url = f"sqlite:///{tmp_path / 'handback.db'}"
    c = cluster_factory(url, MODSYNTH_GRACE_S="0.2")
    c.start_api()
    workers = [c.start_worker(), c.start_worker()]
    design = small_design(c)
    mapping, plan = submit_mapping(c, design), submit_plan(c, design)
    store = Store.open(url)
    by_pid = {w.pid: w for w in workers}
    running = each_once_running(c, [mapping, plan], lambda j: by_pid[worker_pid(j, store)].send_signal(signal.SIGTERM))
    assert [w.wait(timeout=30) for w in workers] == [0, 0]
    back = [c.job(j["id"]) for j in running]
    assert all(b["status"] == "queued" and b["attempts"] == 0 and "handed back on shutdown" in b["error"]
               for b in back), back  # a hand-back spends no attempt (issue 11 item 5)
    c.start_worker(), c.start_worker()
    done = [c.wait_status(j["id"], DONE, JOB_WAIT_S) for j in running]
    assert [(d["status"], d["attempts"], d["error"]) for d in done] == [("succeeded", 1, None)] * 2, (done, c.logs())
    try:
        assert all(kinds(store, d["id"])["requeued"] == 1 for d in done)
    finally:
        store.close()
