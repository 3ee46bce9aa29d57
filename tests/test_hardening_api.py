"""Issue 11 items 6, 7, 8 and 11: database trouble is a 503 with Retry-After, every error
has the documented JSON shape, NUL characters and absurd nesting are a 422, ``/readyz``
sees a broken service; a deleted database gets no 202.  Real SQLite files, the real
PostgreSQL, a real ``modsynth serve`` for the deleted-database case."""
from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

from fastapi.testclient import TestClient

from modsynth.service.app import create_app
from modsynth.service.settings import Settings
from tests.service_harness import ROOT, TINY_SPEC, cluster_factory, db_url, pg_url, wait_for  # noqa: F401


def assert_error(r, status: int, code: str) -> dict:
    assert r.status_code == status, r.text
    body = r.json()
    assert set(body) == {"code", "message", "fields"} and body["code"] == code, body
    return body


def _client(tmp: Path, url: str | None = None, **kw) -> TestClient:
    return TestClient(create_app(Settings(data_dir=tmp, database_url=url, **kw)), raise_server_exceptions=False)


def test_nul_characters_are_422_naming_the_field(db_url: str, tmp_path: Path) -> None:  # noqa: F811
    with _client(tmp_path, db_url) as c:
        body = assert_error(c.post("/designs", json={**TINY_SPEC, "name": "a\x00b"}), 422, "invalid_request")
        assert body["fields"] == [{"field": "name", "message": "contains a NUL character"}]
        obstacle = {"type": "box", "name": "t\x00", "size": [0.1, 0.1, 0.1], "position": [1, 1, 0]}
        body = assert_error(c.post("/designs", json={**TINY_SPEC, "obstacles": [obstacle]}), 422, "invalid_request")
        assert body["fields"][0]["field"] == "obstacles.0.name"
        for url in ("/designs/ab%00c", "/jobs/%00", "/designs?name=%00"):
            assert_error(c.get(url), 422, "invalid_request")
        assert c.get("/designs").json()["total"] == 0


def test_absurd_nesting_is_422(tmp_path: Path) -> None:
    with _client(tmp_path) as c:
        for depth in (500, 100_000):
            raw = '{"task_locations":[{"position":[0.3,0,0.3]}],"catalog":' + '{"a":' * depth + "1" + "}" * depth + "}"
            r = c.post("/designs", content=raw, headers={"content-type": "application/json"})
            assert_error(r, 422, "invalid_request")


def test_malformed_json_names_the_body_not_an_offset(tmp_path: Path) -> None:
    with _client(tmp_path) as c:
        body = assert_error(c.post("/designs", content=b'{"name": x}', headers={"content-type": "application/json"}),
                            422, "invalid_request")
        assert [f["field"] for f in body["fields"]] == ["(body)"] and "not valid JSON" in body["fields"][0]["message"]


def test_head_healthz_is_200(tmp_path: Path) -> None:
    with _client(tmp_path) as c:
        assert c.head("/healthz").status_code == 200


def test_a_corrupt_database_is_503_with_retry_after_and_readyz_sees_it(tmp_path: Path) -> None:
    with _client(tmp_path, readyz_workers=False) as c:
        assert c.get("/readyz").status_code == 200
        db = tmp_path / "modsynth.db"
        for p in tmp_path.glob("modsynth.db*"):
            p.write_bytes(b"this is not a database " * 400)  # in place: the same file, garbage
        c.app.state.store.engine.dispose()  # new connections read the garbage
        for r in (c.get("/designs"), c.post("/designs", json=TINY_SPEC), c.get("/readyz")):
            body = assert_error(r, 503, "unavailable")
            assert r.headers["Retry-After"] == "5"
            assert "not a database" not in body["message"]  # internal text stays in the log
        assert db.exists()


def test_readyz_needs_a_fresh_worker_and_disk_headroom(tmp_path: Path) -> None:
    with _client(tmp_path) as c:
        r = c.get("/readyz")
        body = assert_error(r, 503, "unavailable")
        assert [f["field"] for f in body["fields"]] == ["workers"] and r.headers["Retry-After"]
        c.app.state.store.worker_beat("w1")
        assert c.get("/readyz").json() == {"status": "ready", "checks": {
            "database": "ok", "database_file": "ok", "workers": "ok", "disk": "ok"}}
    with _client(tmp_path, min_free_mb=2**40) as c:  # more headroom than any disk has
        c.app.state.store.worker_beat("w1")
        body = assert_error(c.get("/readyz"), 503, "unavailable")
        assert [f["field"] for f in body["fields"]] == ["disk"]


def test_an_unexpected_error_is_a_500_in_the_documented_shape(tmp_path: Path) -> None:
    app = create_app(Settings(data_dir=tmp_path))

    @app.get("/boom")
    def boom() -> None:
        raise RuntimeError("secret internal detail")

    with TestClient(app, raise_server_exceptions=False) as c:
        body = assert_error(c.get("/boom"), 500, "internal_error")
        assert "secret" not in body["message"] and "ref" in body["message"]


def test_an_unwritable_data_dir_is_named(tmp_path: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("")
    env = {"MODSYNTH_DATA_DIR": str(blocker / "data"), "PATH": "/usr/bin:/bin", "PYTHONPATH": str(ROOT)}
    out = subprocess.run([sys.executable, "-m", "modsynth.worker.cli", "serve", "--workers", "0"], cwd=ROOT, env=env,
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and "MODSYNTH_DATA_DIR" in out.stderr and "Traceback" not in out.stderr, out.stderr


def test_a_deleted_database_gets_503_not_202(cluster_factory, tmp_path: Path) -> None:  # noqa: F811
    data = tmp_path / "data"
    c = cluster_factory(f"sqlite:///{data / 'modsynth.db'}")
    c.start_api(workers=1)
    wait_for(lambda: c.http.get("/readyz").status_code == 200, 30, "/readyz to answer 200")
    assert c.http.post("/designs", json=TINY_SPEC).status_code == 202
    shutil.rmtree(data)
    r = c.http.get("/readyz")
    body = assert_error(r, 503, "unavailable")
    assert "database_file" in [f["field"] for f in body["fields"]] and r.headers["Retry-After"]
    for _ in range(5):
        r = c.http.post("/designs", json=TINY_SPEC)
        assert_error(r, 503, "unavailable")
        assert r.headers["Retry-After"]


def test_a_slow_upload_gets_408_after_the_body_timeout(cluster_factory, tmp_path: Path) -> None:  # noqa: F811
    import socket
    import time

    c = cluster_factory(f"sqlite:///{tmp_path / 'slow.db'}", MODSYNTH_BODY_TIMEOUT_S="1")
    c.start_api()
    with socket.create_connection(("127.0.0.1", c.port), timeout=10) as s:
        s.sendall(b"POST /designs HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\n"
                  b"Content-Length: 1000\r\n\r\n{\"name\": ")  # and then nothing more
        t0 = time.monotonic()
        reply = ""
        while "request_timeout" not in reply and (chunk := s.recv(4096)):
            reply += chunk.decode()
    assert reply.startswith("HTTP/1.1 408") and '"code":"request_timeout"' in reply, reply
    assert time.monotonic() - t0 < 5


def test_a_design_read_does_not_load_the_spec(tmp_path: Path) -> None:
    with _client(tmp_path) as c:
        did = c.post("/designs", json=TINY_SPEC).json()["id"]
        store = c.app.state.store
        light = store.get_design(did, with_spec=False)
        assert light.spec == {} and light.summary["n_task_locations"] == 1
        assert c.get(f"/designs/{did}").json()["spec"]["dof_candidates"] == TINY_SPEC["dof_candidates"]
        assert c.get(f"/designs/{did}/spec").json()["max_starts"] == TINY_SPEC["max_starts"]


def test_a_dropped_postgresql_schema_is_503_not_202(pg_url: str, tmp_path: Path) -> None:  # noqa: F811
    from sqlalchemy import create_engine, text

    from tests.service_harness import PG_ADMIN_URL

    schema = pg_url.rsplit("%3D", 1)[1]
    with _client(tmp_path, pg_url, readyz_workers=False) as c:
        assert c.get("/readyz").status_code == 200
        admin = create_engine(PG_ADMIN_URL)
        with admin.begin() as conn:  # the database loses its tables under the running API
            conn.execute(text(f'DROP SCHEMA "{schema}" CASCADE'))
            conn.execute(text(f'CREATE SCHEMA "{schema}"'))  # for the fixture's own DROP
        admin.dispose()
        for r in (c.post("/designs", json=TINY_SPEC), c.get("/designs"), c.get("/readyz")):
            body = assert_error(r, 503, "unavailable")
            assert r.headers["Retry-After"] and "relation" not in body["message"]
