"""The HTTP contract in-process (FastAPI TestClient over a real SQLite file; no workers)."""
from __future__ import annotations

import json
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from modsynth.service.app import create_app
from modsynth.service.settings import Settings
from tests.service_harness import TINY_SPEC


@pytest.fixture
def client(tmp_path: Path):
    settings = Settings(data_dir=tmp_path, max_body_bytes=4096)
    with TestClient(create_app(settings)) as c:
        yield c


def assert_error(r, status: int, code: str) -> dict:
    assert r.status_code == status, r.text
    body = r.json()
    assert set(body) == {"code", "message", "fields"} and body["code"] == code
    return body


def test_submit_answers_202_queued_with_links(client: TestClient) -> None:
    r = client.post("/designs", json=TINY_SPEC)
    assert r.status_code == 202
    body = r.json()
    assert body["status"] == "queued"
    job = client.get(body["links"]["job"]).json()
    assert job["status"] == "queued" and job["attempts"] == 0 and job["progress"] == 0
    assert job["design_id"] == body["id"] and job["started_at"] is None
    design = client.get(body["links"]["design"]).json()
    assert design["spec"] == {"name": "tiny", "n_task_locations": 1, "n_obstacles": 0,
                              "dof_candidates": [2], "payload_kg": 0.0, "seed": 0}
    assert design["result"] is None and design["artifacts"] == []


def test_the_links_reach_every_route_of_a_design(client: TestClient) -> None:
    """Issue 25, item 5: the POST's links name every download of a design, its views, the
    MoveIt package, the trajectories and where to post plans and mappings (each format too)."""
    body = client.post("/designs", json=TINY_SPEC).json()
    links = body["links"]
    flat = {links[k] for k in links if k != "plots"} | set(links["plots"].values())
    paths = {u.split("?")[0] for u in flat}
    doc = client.app.openapi()
    plots = doc["paths"]["/designs/{design_id}/plots/{name}.png"]["get"]["parameters"]
    names = next(p["schema"]["enum"] for p in plots if p["name"] == "name")
    for route in doc["paths"]:
        if route.startswith("/designs/{design_id}"):
            for filled in ([route.replace("{name}", n) for n in names] if "{name}" in route else [route]):
                assert filled.replace("{design_id}", body["id"]) in paths, filled
    for route, param in (("bom", "format"), ("trajectories", "format")):
        assert {f"/designs/{body['id']}/{route}?format={f}" for f in ("json", "csv")} <= flat


def test_idempotency_key_replays_the_same_design(client: TestClient) -> None:
    h = {"Idempotency-Key": "abc"}
    first = client.post("/designs", json=TINY_SPEC, headers=h)
    again = client.post("/designs", json=TINY_SPEC, headers=h)
    assert (first.status_code, again.status_code) == (202, 200)
    assert first.json()["id"] == again.json()["id"]
    other = client.post("/designs", json={**TINY_SPEC, "seed": 7}, headers=h)
    assert_error(other, 409, "conflict")
    assert client.get("/designs").json()["total"] == 1


def test_bad_spec_is_422_naming_the_field(client: TestClient) -> None:
    bad = {**TINY_SPEC, "task_locations": [{"position": [0.3, 0.0]}]}
    body = assert_error(client.post("/designs", json=bad), 422, "invalid_request")
    assert [f["field"] for f in body["fields"]] == ["task_locations.0.position"]
    assert "task_locations.0.position" in body["message"]
    body = assert_error(client.post("/designs", json={**TINY_SPEC, "dof_candidates": [3, 2]}),
                        422, "invalid_request")
    assert body["fields"][0]["field"] == "dof_candidates"
    assert_error(client.post("/designs", content=b"{not json", headers={"content-type": "application/json"}),
                 422, "invalid_request")
    # model-level checks name their field too, not "(body)"
    body = assert_error(client.post("/designs", json={**TINY_SPEC, "dof_candidates": [3, 9]}), 422, "invalid_request")
    assert [f["field"] for f in body["fields"]] == ["dof_candidates"] and "at most 8" in body["fields"][0]["message"]
    mesh = {"type": "mesh", "vertices": [[0, 0, 0], [1, 0, 0], [0, 1, 0]], "faces": [[0, 1, 7]]}
    body = assert_error(client.post("/designs", json={**TINY_SPEC, "obstacles": [mesh]}), 422, "invalid_request")
    assert [f["field"] for f in body["fields"]] == ["obstacles.0.mesh.faces"]
    # a custom catalog with Infinity is refused at the door (JSON's Infinity literal, as Python writes it)
    raw = json.dumps({**TINY_SPEC, "catalog": {"actuators": {"L": {"mass_kg": float("inf")}}}})
    body = assert_error(client.post("/designs", content=raw.encode(), headers={"content-type": "application/json"}),
                        422, "invalid_request")
    assert body["fields"][0]["field"].startswith("catalog") and "mass_kg" in ": ".join(body["fields"][0].values())
    body = assert_error(client.post("/designs", json={**TINY_SPEC, "name_prefix": "2-arms"}), 422, "invalid_request")
    assert [f["field"] for f in body["fields"]] == ["name_prefix"]  # the ROS name prefix (issue 25, item 7)
    assert client.get("/designs").json()["total"] == 0  # nothing was queued


def test_body_over_the_limit_is_413(client: TestClient) -> None:
    big = {**TINY_SPEC, "description": "x" * 4000, "name": "y" * 200}
    assert_error(client.post("/designs", json=big), 413, "body_too_large")

    def chunks():  # no Content-Length: the limit applies to the streamed body
        data = json.dumps(big).encode()
        for i in range(0, len(data), 1000):
            yield data[i:i + 1000]

    assert_error(client.post("/designs", content=chunks(), headers={"content-type": "application/json"}),
                 413, "body_too_large")


def test_unknown_ids_are_404(client: TestClient) -> None:
    assert_error(client.get("/jobs/nope"), 404, "not_found")
    assert_error(client.post("/jobs/nope/cancel"), 404, "not_found")
    assert_error(client.get("/designs/nope"), 404, "not_found")
    for path in ("urdf", "srdf", "bom", "paths", "spec", "result", "artifacts.zip"):
        assert_error(client.get(f"/designs/nope/{path}"), 404, "not_found")
    assert_error(client.get("/no-such-route"), 404, "http_404")


def test_artifacts_of_a_queued_design_are_404_saying_so(client: TestClient) -> None:
    d = client.post("/designs", json=TINY_SPEC).json()
    body = assert_error(client.get(d["links"]["urdf"]), 404, "artifact_not_available")
    assert "queued" in body["message"] and "robot.urdf" in body["message"]
    assert "bom.csv" in client.get(f"/designs/{d['id']}/bom?format=csv").json()["message"]
    assert_error(client.get(f"/designs/{d['id']}/bom?format=xml"), 422, "invalid_request")


def test_cancel_a_queued_job(client: TestClient) -> None:
    d = client.post("/designs", json=TINY_SPEC).json()
    r = client.post(d["links"]["cancel"])
    assert r.status_code == 200 and r.json()["status"] == "cancelled"
    assert r.json()["finished_at"] is not None
    assert client.post(d["links"]["cancel"]).json()["status"] == "cancelled"  # idempotent
    assert client.get(d["links"]["design"]).json()["status"] == "cancelled"
    body = assert_error(client.get(d["links"]["urdf"]), 404, "artifact_not_available")
    assert "ended cancelled without robot.urdf" in body["message"]


def test_designs_are_paginated_newest_first(client: TestClient) -> None:
    ids = [client.post("/designs", json={**TINY_SPEC, "seed": i}).json()["id"] for i in range(5)]
    p1 = client.get("/designs?limit=2").json()
    assert p1["total"] == 5 and [i["id"] for i in p1["items"]] == ids[::-1][:2]
    p2 = client.get(p1["next"]).json()
    p3 = client.get(p2["next"]).json()
    assert [i["id"] for i in p2["items"] + p3["items"]] == ids[::-1][2:]
    assert p3["next"] is None
    assert_error(client.get("/designs?limit=0"), 422, "invalid_request")


def test_healthz_and_modules(client: TestClient) -> None:
    assert client.get("/healthz").json() == {"status": "ok"}
    shipped = json.loads((Path(__file__).resolve().parent.parent / "engine/data/catalog.json").read_text())
    r = client.get("/modules")
    assert r.status_code == 200 and r.json() == shipped
    assert {"H", "L"} <= set(r.json()["actuators"])


def test_service_does_not_import_worker_stages() -> None:
    import ast

    for path in Path("service").glob("*.py"):
        tree = ast.parse(path.read_text())
        names = [a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names]
        names += [n.module or "" for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)]
        assert not [m for m in names if m.split(".")[0] == "worker"], path


def test_settings_refuse_a_heartbeat_too_slow_for_the_lease() -> None:
    from pydantic import ValidationError

    with pytest.raises(ValidationError, match="heartbeat_s"):
        Settings(lease_s=3, heartbeat_s=2)
    assert Settings(lease_s=3, heartbeat_s=0.3).url().startswith("sqlite:///")
