"""Issue 11 item 3: optional API keys, ownership, rate limit and quota (429 + Retry-After),
DELETE /designs/{id} and retention; schemathesis over the API with auth on.  Real SQLite
files and the real PostgreSQL (ownership is a query)."""
from __future__ import annotations

import logging
import time
from pathlib import Path

import pytest
import schemathesis
from fastapi.testclient import TestClient
from hypothesis import HealthCheck, given, settings as hsettings
from schemathesis.checks import positive_data_acceptance

from modsynth.service.app import create_app
from modsynth.service.settings import Settings
from modsynth.service.store import Store
from tests.service_harness import TINY_SPEC, db_url  # noqa: F401

KEYS = "alice=alice-key-0001,bob=bob-key-00002"
A, B, ADMIN = {"X-API-Key": "alice-key-0001"}, {"X-API-Key": "bob-key-00002"}, {"X-API-Key": "ops-key-000003"}


def _client(tmp: Path, url: str | None = None, **kw) -> TestClient:
    s = Settings(data_dir=tmp, database_url=url, api_keys=KEYS, admin_keys="ops=ops-key-000003", **kw)
    return TestClient(create_app(s), raise_server_exceptions=False)


def test_a_key_sees_only_its_own_designs(db_url: str, tmp_path: Path) -> None:  # noqa: F811
    with _client(tmp_path, db_url) as c:
        mine = c.post("/designs", json=TINY_SPEC, headers=A).json()
        theirs = c.post("/designs", json={**TINY_SPEC, "name": "bob's"}, headers=B).json()
        for r in (c.get(f"/designs/{mine['id']}", headers=B), c.get(f"/jobs/{mine['job_id']}", headers=B),
                  c.post(f"/jobs/{mine['job_id']}/cancel", headers=B), c.delete(f"/designs/{mine['id']}", headers=B),
                  c.get(f"/designs/{mine['id']}/spec", headers=B), c.get(f"/designs/{mine['id']}/urdf", headers=B)):
            assert r.status_code == 404 and r.json()["code"] in ("not_found", "artifact_not_available"), r.text
        assert [d["id"] for d in c.get("/designs", headers=B).json()["items"]] == [theirs["id"]]
        assert c.get(f"/jobs/{mine['job_id']}", headers=A).json()["status"] == "queued"  # not cancelled by bob
        assert c.get("/designs", headers=ADMIN).json()["total"] == 2
        assert c.get(f"/designs/{mine['id']}", headers=ADMIN).status_code == 200
        assert c.get("/designs", headers={"Authorization": "Bearer alice-key-0001"}).json()["total"] == 1


def test_no_or_a_wrong_key_is_401_and_ops_routes_stay_open(tmp_path: Path) -> None:
    with _client(tmp_path) as c:
        for headers in ({}, {"X-API-Key": "not-a-key-at-all"}):
            r = c.get("/designs", headers=headers)
            assert r.status_code == 401 and r.json()["code"] == "unauthorized"
            assert c.post("/designs", json=TINY_SPEC, headers=headers).status_code == 401
        assert c.get("/healthz").status_code == 200 and c.get("/modules").status_code == 200


def test_idempotency_keys_are_scoped_to_the_api_key(tmp_path: Path) -> None:
    with _client(tmp_path) as c:
        a = c.post("/designs", json=TINY_SPEC, headers={**A, "Idempotency-Key": "k1"})
        b = c.post("/designs", json={**TINY_SPEC, "seed": 1}, headers={**B, "Idempotency-Key": "k1"})
        assert a.status_code == b.status_code == 202 and a.json()["id"] != b.json()["id"]


def test_the_rate_limit_is_429_with_retry_after(tmp_path: Path) -> None:
    with _client(tmp_path, rate_per_min=3) as c:
        codes = [c.post("/designs", json=TINY_SPEC, headers=A).status_code for _ in range(4)]
        assert codes == [202, 202, 202, 429]
        r = c.post("/designs", json=TINY_SPEC, headers=A)
        assert r.status_code == 429 and r.json()["code"] == "too_many_requests" and int(r.headers["Retry-After"]) >= 1
        assert c.post("/designs", json=TINY_SPEC, headers=B).status_code == 202  # per key
        assert c.get("/designs", headers=A).status_code == 200  # reads are not limited


def test_the_quota_is_429_with_retry_after_and_delete_frees_it(tmp_path: Path) -> None:
    with _client(tmp_path, quota_designs=1) as c:
        first = c.post("/designs", json=TINY_SPEC, headers=A).json()
        r = c.post("/designs", json=TINY_SPEC, headers=A)
        assert r.status_code == 429 and "quota" in r.json()["message"] and r.headers["Retry-After"]
        r = c.delete(f"/designs/{first['id']}", headers=A)
        assert r.status_code == 409 and "cancel it first" in r.json()["message"]  # its job is queued
        c.post(f"/jobs/{first['job_id']}/cancel", headers=A)
        assert c.delete(f"/designs/{first['id']}", headers=A).status_code == 204
        assert c.get(f"/designs/{first['id']}", headers=A).status_code == 404
        assert c.get(f"/jobs/{first['job_id']}", headers=A).status_code == 404
        assert c.post("/designs", json=TINY_SPEC, headers=A).status_code == 202


def test_retention_purges_ended_designs_only(db_url: str) -> None:  # noqa: F811
    store = Store.open(db_url)
    try:
        old, _ = store.create_design(TINY_SPEC, 3)
        store.request_cancel(old.job.id)  # ended
        live, _ = store.create_design(TINY_SPEC, 3)  # queued: kept whatever its age
        assert store.purge_before(time.time() - 3600) == 0  # both younger than an hour
        assert store.purge_before(time.time() + 1) == 1
        assert store.get_design(old.id) is None and store.get_job(old.job.id) is None
        assert store.get_design(live.id) is not None
    finally:
        store.close()


def test_without_keys_it_runs_open_and_says_so(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    with caplog.at_level(logging.WARNING, logger="modsynth.api"):
        with TestClient(create_app(Settings(data_dir=tmp_path))) as c:
            assert c.post("/designs", json=TINY_SPEC).status_code == 202
            assert c.get("/designs").json()["total"] == 1
    assert any("authentication is off" in r.getMessage() for r in caplog.records)


def test_the_openapi_document_declares_the_security_scheme() -> None:
    doc = create_app(Settings()).openapi()
    assert doc["components"]["securitySchemes"]["APIKeyHeader"] == {
        "type": "apiKey", "in": "header", "name": "X-API-Key",
        "description": "an API key of MODSYNTH_API_KEYS (only when keys are configured)"}
    assert doc["paths"]["/designs"]["post"]["security"] == [{"APIKeyHeader": []}]
    assert "security" not in doc["paths"]["/healthz"]["get"]
    assert "429" in doc["paths"]["/designs"]["post"]["responses"] and "delete" in doc["paths"]["/designs/{design_id}"]


@pytest.fixture(scope="module")
def auth_schema(tmp_path_factory: pytest.TempPathFactory):
    s = Settings(data_dir=tmp_path_factory.mktemp("auth-schema"), api_keys=KEYS, max_body_bytes=64 * 1024,
                 readyz_workers=False, rate_per_min=0)
    app = create_app(s)
    with TestClient(app):
        yield schemathesis.openapi.from_asgi("/openapi.json", app)


OPERATIONS = [op.ok() for op in schemathesis.openapi.from_dict(create_app(Settings()).openapi()).get_all_operations()]


@pytest.mark.timeout(120)
@pytest.mark.parametrize("label", [op.label for op in OPERATIONS])
def test_api_conforms_to_its_schema_with_auth_on(auth_schema, label: str) -> None:
    method, path = label.split(" ", 1)
    operation = auth_schema[path][method]

    @given(case=operation.as_strategy())
    @hsettings(max_examples=10, deadline=None, suppress_health_check=list(HealthCheck), database=None)
    def run(case: schemathesis.Case) -> None:
        case.call_and_validate(headers=A, excluded_checks=[positive_data_acceptance])

    run()
