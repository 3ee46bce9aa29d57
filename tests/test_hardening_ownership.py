"""Issue 24 items 1, 4 and 8: ownership is checked in one place (a walk over every route of
the OpenAPI document as key A against key B's finished objects), the quota counts every
design and plan whatever route makes it, and the viewer's scripts need no key.

A real SQLite file; B's design and plan are run to the end by a real worker (forked attempt
processes), so that a route that skipped the check would answer 200, not 404 for another
reason; the app has the engine's renderer, exporter and importer, as ``modsynth serve``."""
from __future__ import annotations

import json
import re
from pathlib import Path
from types import SimpleNamespace
from typing import Iterator

import pytest
from fastapi.testclient import TestClient

from modsynth.service.app import create_app
from modsynth.service.settings import Settings
from modsynth.service.store import Store
from tests.service_harness import ROOT, TINY_SPEC
from modsynth.worker.exports import DesignExports
from modsynth.worker.pages import DesignPages
from modsynth.worker.runner import Worker
from modsynth.worker.task_imports import TaskImports

KEYS = "alice=alice-key-0001,bob=bob-key-00002"
A, B = {"X-API-Key": "alice-key-0001"}, {"X-API-Key": "bob-key-00002"}
PLAN = json.loads((ROOT / "examples" / "plan_request.json").read_text())
MAPPING = json.loads((ROOT / "examples" / "heavy_only_mapping.json").read_text())
COBRA = json.loads((ROOT / "tests" / "data" / "cobra" / "simple" / "PTP_1.json").read_text())
#: a body for each POST route (a valid one, so that only ownership can refuse it)
BODIES = {"/designs/{design_id}/plans": PLAN, "/designs/{design_id}/mappings": MAPPING}


def _app(tmp: Path, **kw) -> TestClient:
    s = Settings(data_dir=tmp, api_keys=KEYS, rate_per_min=0, readyz_workers=False, **kw)
    return TestClient(create_app(s, pages=DesignPages(), exporter=DesignExports(), importer=TaskImports()),
                      raise_server_exceptions=False)


def _run_queued(tmp: Path) -> None:
    """Run every queued job to its end with a real worker on the same database file."""
    settings = Settings(data_dir=tmp)
    store = Store.open(settings.url())
    try:
        worker = Worker(store, settings, worker_id="test")
        while (job := store.claim(worker.id, settings.lease_s)) is not None:
            worker.run_job(job)
    finally:
        store.close()


@pytest.fixture(scope="module")
def bobs(tmp_path_factory: pytest.TempPathFactory) -> Iterator[SimpleNamespace]:
    """Bob's finished design and plan (and the data dir they live in)."""
    tmp = tmp_path_factory.mktemp("ownership")
    with _app(tmp) as c:
        d = c.post("/designs", json=TINY_SPEC, headers=B).json()
    _run_queued(tmp)
    with _app(tmp) as c:
        assert c.get(f"/jobs/{d['job_id']}", headers=B).json()["status"] == "succeeded"
        p = c.post(f"/designs/{d['id']}/plans", json=PLAN, headers=B).json()
    _run_queued(tmp)
    yield SimpleNamespace(tmp=tmp, design=d["id"], job=d["job_id"], plan=p["id"], plan_job=p["job_id"])


def test_every_route_answers_404_to_another_keys_objects(bobs: SimpleNamespace) -> None:
    """Every operation of the OpenAPI document whose path names an object, called by alice
    with bob's ids: 404 (the document declares no 403).  Bob himself gets no 404 from the
    reads, so the objects exist and are complete: a route that forgot the check would leak."""
    ids = {"design_id": bobs.design, "job_id": bobs.job, "plan_id": bobs.plan, "name": "joints"}
    with _app(bobs.tmp) as c:
        doc = c.get("/openapi.json").json()
        walked = []
        for path, ops in doc["paths"].items():
            params = re.findall(r"{(\w+)}", path)
            if not params:
                continue
            assert set(params) <= set(ids), f"{path}: a path parameter this test does not know: {params}"
            url = path.format(**ids)
            for method in ops:
                body = BODIES.get(path)
                r = c.request(method.upper(), url, headers=A, json=body)
                assert r.status_code == 404, (method, path, r.status_code, r.text[:200])
                assert r.json()["code"] in ("not_found", "artifact_not_available"), r.text
                assert "403" not in ops[method]["responses"]
                walked.append((method, path))
                if method == "get":
                    own = c.get(url, headers=B)
                    assert own.status_code == 200, (path, own.text[:300])
        assert len(walked) >= 19 and ("get", "/designs/{design_id}/plots/{name}.png") in walked
        # the routes without an id: alice's listing does not show bob's design
        assert c.get("/designs", headers=A).json()["total"] == 0
        assert c.get(f"/jobs/{bobs.job}", headers=B).json()["status"] == "succeeded"  # alice's POSTs did nothing


def test_viewer_assets_need_no_key(bobs: SimpleNamespace) -> None:
    with _app(bobs.tmp) as c:
        page = c.get(f"/designs/{bobs.design}/viewer", headers=B).text
        scripts = re.findall(r'src="/viewer-assets/([^"]+)"', page)
        assert scripts, page[:500]
        for name in scripts:
            r = c.get(f"/viewer-assets/{name}")  # no key, as a browser loads a <script>
            assert r.status_code == 200 and len(r.content) > 1000 and "javascript" in r.headers["content-type"]
        assert c.get(f"/designs/{bobs.design}/viewer").status_code == 401  # the page itself holds data


def test_the_quota_counts_every_route_that_makes_a_design(bobs: SimpleNamespace) -> None:
    """Bob keeps a design and a plan (2); with a quota of 3, one more design reaches it, and
    then each creating route is a 429: designs, CoBRA, files, mappings and plans."""
    with _app(bobs.tmp, quota_designs=3) as c:
        extra = c.post("/designs", json={**TINY_SPEC, "seed": 5}, headers=B)
        assert extra.status_code == 202, extra.text
        before = c.get("/designs", headers=B).json()["total"]
        attempts = {
            "designs": c.post("/designs", json={**TINY_SPEC, "seed": 6}, headers=B),
            "cobra": c.post("/designs/cobra", content=json.dumps(COBRA),
                            headers={**B, "Content-Type": "application/vnd.cobra.task+json"}),
            "files": c.post("/designs/files", files={"spec": ("spec.json", json.dumps(TINY_SPEC), "application/json")},
                            headers=B),
            "mappings": c.post(f"/designs/{bobs.design}/mappings", json=MAPPING, headers=B),
            "plans": c.post(f"/designs/{bobs.design}/plans", json=PLAN, headers=B),
        }
        for route, r in attempts.items():
            assert r.status_code == 429, (route, r.text)
            assert "quota of 3" in r.json()["message"] and int(r.headers["Retry-After"]) >= 1, route
        assert c.get("/designs", headers=B).json()["total"] == before
        # another key is not affected
        assert c.post("/designs", json=TINY_SPEC, headers=A).status_code == 202
        c.post(f"/jobs/{extra.json()['job_id']}/cancel", headers=B)
        assert c.delete(f"/designs/{extra.json()['id']}", headers=B).status_code == 204
        assert c.post("/designs", json={**TINY_SPEC, "seed": 7}, headers=B).status_code == 202  # room again
