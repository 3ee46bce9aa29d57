"""``GET /designs/{id}/moveit.zip`` and ``/trajectories`` on a real server (``modsynth
serve`` with a worker process, SQLite): the files are those the CLI writes for the same
design, and a server without the engine's exporter says so."""
from __future__ import annotations

import io
import json
import zipfile
from pathlib import Path

import yaml

from tests.service_harness import cluster_factory, JOB_WAIT_S  # noqa: F401
from tests.test_moveit_export import ROBOT, SPEC
from modsynth.engine.export.moveit import package_files
from modsynth.engine.export.trajectories import trajectories_csv, trajectories_json


def test_moveit_zip_and_trajectories_from_the_api(cluster_factory, tmp_path: Path) -> None:  # noqa: F811
    c = cluster_factory(f"sqlite:///{tmp_path / 'moveit.db'}")
    c.start_api(workers=1)
    d = c.submit(SPEC)
    assert d["status"] == "queued"
    r = c.http.get(f"/designs/{d['id']}/moveit.zip")  # before the job ends: 404 saying why
    assert r.status_code == 200 or (r.status_code == 404 and r.json()["code"] == "artifact_not_available"), r.text
    assert c.wait_status(d["job_id"], {"succeeded", "infeasible", "failed"}, JOB_WAIT_S)["status"] == "succeeded", c.logs()
    spec = c.http.get(f"/designs/{d['id']}/spec").json()  # as stored: defaults filled in
    urdf = c.http.get(f"/designs/{d['id']}/urdf").text
    srdf = c.http.get(f"/designs/{d['id']}/srdf").text
    paths = c.http.get(f"/designs/{d['id']}/paths").text

    r = c.http.get(f"/designs/{d['id']}/moveit.zip")
    assert r.status_code == 200 and r.headers["content-type"] == "application/zip"
    assert r.headers["content-disposition"] == 'attachment; filename="moveit-export-moveit.zip"'
    z = zipfile.ZipFile(io.BytesIO(r.content))
    got = {n.split("/", 1)[1]: z.read(n).decode() for n in z.namelist()}
    assert {n.split("/", 1)[0] for n in z.namelist()} == {f"{ROBOT}_moveit_config"}
    stamp = yaml.safe_load(got[".setup_assistant"])["moveit_setup_assistant_config"]["package_settings"]
    _, expected = package_files(spec, urdf, srdf, stamp["generated_timestamp"], paths)  # with its planned segments
    assert got == expected

    for fmt, make in (("json", trajectories_json), ("csv", trajectories_csv)):
        r = c.http.get(f"/designs/{d['id']}/trajectories", params={"format": fmt})
        assert r.status_code == 200, r.text
        assert r.text == make(paths)
        assert r.headers["content-disposition"] == f'attachment; filename="moveit-export-trajectories.{fmt}"'
    assert json.loads(c.http.get(f"/designs/{d['id']}/trajectories").text)["segments"][0]["ok"] is True
    assert c.http.get(f"/designs/{d['id']}/trajectories", params={"format": "xml"}).status_code == 422
    assert c.http.get("/designs/nope/moveit.zip").json()["code"] == "not_found"


def test_a_server_without_the_exporter_says_so(tmp_path: Path) -> None:
    from fastapi.testclient import TestClient

    from modsynth.service.app import create_app
    from modsynth.service.settings import Settings

    with TestClient(create_app(Settings(data_dir=tmp_path))) as client:
        d = client.post("/designs", json=SPEC).json()
        for route in ("moveit.zip", "trajectories"):
            r = client.get(f"/designs/{d['id']}/{route}")
            assert r.status_code == 404 and "exporter" in r.json()["message"], r.text
