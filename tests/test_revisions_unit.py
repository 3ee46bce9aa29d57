"""Plans and mappings in-process: the branch choice against brute force, the catalog merge
patch, the migration of an older database, and the HTTP contract of the new routes (a real
SQLite file, no workers)."""
from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest
from fastapi.testclient import TestClient
from sqlalchemy import text

from modsynth.service.app import create_app
from modsynth.engine.modules.catalog import deep_merge, load_catalog
from modsynth.service.settings import Settings
from modsynth.service.store import Store
from tests.modules_helpers import TABLE2_DH, TABLE2_THETA
from tests.service_harness import TINY_SPEC, db_url  # noqa: F401
from modsynth.engine.modules.combinations import rank
from modsynth.engine.modules.mapping import map_dh
from modsynth.engine.replan import choose_branches


@pytest.mark.parametrize("seed", range(5))
def test_branch_choice_is_the_least_total_joint_distance(seed: int) -> None:
    rng = np.random.default_rng(seed)
    counts = rng.integers(0, 4, 6)
    counts[0] = max(counts[0], 1)
    branches = [[rng.uniform(-3, 3, 3) for _ in range(k)] for k in counts]
    choice = choose_branches(branches)
    assert [c is None for c in choice] == [k == 0 for k in counts]
    runs = [list(g) for ok, g in itertools.groupby(range(len(counts)), key=lambda k: counts[k] > 0) if ok]

    def cost(run, pick):
        return sum(np.linalg.norm(branches[b][pick[i + 1]] - branches[a][pick[i]])
                   for i, (a, b) in enumerate(zip(run[:-1], run[1:])))
    for run in runs:  # brute force over every branch sequence of each reachable run
        best = min(cost(run, p) for p in itertools.product(*[range(counts[k]) for k in run]))
        assert cost(run, [choice[k] for k in run]) == pytest.approx(best, abs=1e-12)


def test_catalog_merge_patch_null_removes_and_light_free_catalog_ranks_all_heavy() -> None:
    assert deep_merge({"a": {"b": 1, "c": 2}, "d": 3}, {"a": {"b": None}, "d": None}) == {"a": {"c": 2}}
    cat = load_catalog({"actuators": {"L": None}})
    assert set(cat.actuators) == {"H"} and cat.modules_in_series("L") == 0 and cat.modules_in_series("H") == 4
    m = map_dh(TABLE2_DH, cat)
    assert [c.variants for c in rank(m, cat, TABLE2_THETA, np.eye(4), 0.04, 0.5)] == ["HHH"]
    with pytest.raises(ValueError, match="at least one actuator"):
        load_catalog({"actuators": {"H": None, "L": None}})
    with pytest.raises(ValueError, match=r"catalog\.casings: casings lacks the actuator variant\(s\) \['L'\]"):
        load_catalog({"casings": {"L": None}})


def test_an_older_database_gains_the_new_columns_and_keeps_its_jobs(db_url: str) -> None:  # noqa: F811
    store = Store.open(db_url)
    old, _ = store.create_design(TINY_SPEC, 3)
    with store.engine.begin() as c:  # as a database made before job kinds existed
        c.execute(text("DROP TABLE plans"))
        c.execute(text("ALTER TABLE jobs DROP COLUMN kind"))
        c.execute(text("ALTER TABLE designs DROP COLUMN revision_of"))
    store.close()
    store = Store.open(db_url)
    try:
        assert store.get_job(old.job.id).kind == "design" and store.get_design(old.id).revision_of is None
        plan = store.create_plan(old.id, {"task_locations": [{"position": [0.3, 0.0, 0.3]}]}, 3)
        assert [store.claim("w", 30).kind, store.claim("w", 30).kind] == ["design", "planning"]
        assert store.get_plan(plan.job.id, by_job=True).id == plan.id
    finally:
        store.close()


@pytest.fixture
def client(tmp_path: Path):
    with TestClient(create_app(Settings(data_dir=tmp_path))) as c:
        yield c


def _finished_design(client: TestClient, result: dict) -> str:
    """A design whose job a worker has finished with ``result`` (a stand-in outcome: these
    tests check the routes' validation, not the engine)."""
    d = client.post("/designs", json=TINY_SPEC).json()
    store: Store = client.app.state.store
    job = store.claim("w", 30)
    assert store.finish(job, result, {})
    return d["id"]


def test_plan_and_mapping_routes_validate_and_queue(client: TestClient) -> None:
    queued = client.post("/designs", json=TINY_SPEC).json()["id"]
    body = {"task_locations": [{"position": [0.3, 0.0, 0.3]}]}
    r = client.post(f"/designs/{queued}/plans", json=body)
    assert r.status_code == 409 and "no as-built arm" in r.json()["message"]
    assert client.post(f"/designs/{queued}/mappings", json={"catalog": {}}).status_code == 409
    assert client.post("/designs/nope/plans", json=body).json()["code"] == "not_found"
    store: Store = client.app.state.store
    assert store.request_cancel(store.get_design(queued).job.id).status.value == "cancelled"
    done = _finished_design(client, {"status": "succeeded", "dof": 2, "dh": [{"a": 0.1, "alpha": 0.0, "d": 0.1}] * 2,
                                     "joint_values": [[0.0, 0.0]], "as_built": {"dh": [], "feasible": True},
                                     "modules": {"units": ["L1", "L4"], "combinations": []}})
    r = client.post(f"/designs/{done}/plans", json={"task_locations": [{"position": [0.3, 0.0]}]})
    assert r.status_code == 422 and r.json()["fields"][0]["field"] == "task_locations.0.position"
    box = {"type": "box", "size": [0.1, 0.1, 0.1]}
    r = client.post(f"/designs/{done}/plans", json={"task_locations": [{"position": [0.3, 0, 0.3]}] * 50,
                                                    "obstacles": [box] * 41})
    assert r.status_code == 422 and r.json()["fields"][0]["field"] == "obstacles"
    r = client.post(f"/designs/{done}/mappings", json={"catalog": {"actuators": {"H": {"mass_kg": -1}}}})
    assert r.status_code == 422 and r.json()["fields"][0]["field"] == "catalog.actuators.H.mass_kg"
    r = client.post(f"/designs/{done}/mappings", json={"catalog": {"actuators": {"H": {"epsilon": 0}, "L": None}}})
    assert r.status_code == 422 and r.json()["fields"][0] == {
        "field": "catalog.actuators", "message": "the catalog builds at most 1 joints (epsilon + 1 modules per "
                                                 "variant in series); the design has 2"}
    plan = client.post(f"/designs/{done}/plans", json=body)
    assert plan.status_code == 202
    p = plan.json()
    job = client.get(p["links"]["job"]).json()
    assert (job["kind"], job["plan_id"], job["design_id"], job["status"]) == ("planning", p["id"], done, "queued")
    view = client.get(p["links"]["plan"]).json()
    assert view["status"] == "queued" and view["obstacles"] == "design" and view["result"] is None
    r = client.get(p["links"]["paths"])
    assert r.status_code == 404 and r.json()["code"] == "artifact_not_available" and "queued" in r.json()["message"]
    assert client.get("/plans/nope").json()["code"] == "not_found"
    rev = client.post(f"/designs/{done}/mappings", json={"catalog": {"actuators": {"L": None}}, "name": "heavy"})
    assert rev.status_code == 202 and rev.json()["revision_of"] == done
    view = client.get(rev.json()["links"]["design"]).json()
    assert view["revision_of"] == done and view["name"] == "heavy" and view["spec"]["dof_candidates"] == [2]
    assert client.get(rev.json()["links"]["job"]).json()["kind"] == "mapping"
    assert client.get(f"/jobs/{client.get(f'/designs/{done}').json()['job']['id']}").json()["kind"] == "design"
