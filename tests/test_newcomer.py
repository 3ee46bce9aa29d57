"""Issue 12, a newcomer's first hour: one test (or a few) per numbered finding, each of
which failed on the code the issue was filed against.  The README's own commands run in
tests/test_readme.py, the API end to end (Location, progress, downloads, log lines) in
tests/test_e2e_service.py, the runtime-only install in tests/test_packaging.py."""
from __future__ import annotations

import argparse
import csv
import io
import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from modsynth.service.app import create_app
from modsynth.service.settings import Settings
from modsynth.engine.spec import TaskSpec
from modsynth.service.store import Store
from tests.service_harness import ROOT, TINY_SPEC, db_url, pg_url, DESIGN_RUN_S  # noqa: F401  (fixtures)
from modsynth.worker.cli import build_parser
from modsynth.engine.task import prepare_task

MEDIUM = {"name": "medium", "task_locations": [{"position": [0.3, 0.0, 0.3]}, {"position": [0.1, 0.3, 0.4]}],
          "dof_candidates": [1, 2], "max_starts": 300}


def modsynth(*args: str, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "modsynth.worker.cli", *args], cwd=ROOT, capture_output=True,
                          text=True, timeout=DESIGN_RUN_S, **kw)


# ---- 1. IK tolerances default to the spec's; per-target overrides ---------------------


def test_ik_tolerances_default_to_the_task_spec_and_targets_override_them(tmp_path: Path, paper_cli) -> None:
    args = build_parser().parse_args(["ik", "robot.urdf", "--position", "0.3", "0", "0.3"])
    spec = TaskSpec.model_validate(TINY_SPEC)
    assert (args.position_tolerance, args.orientation_tolerance) == (spec.position_tolerance,
                                                                     spec.orientation_tolerance)
    shipped = json.loads((ROOT / "examples" / "targets.json").read_text())
    paper = json.loads((ROOT / "examples" / "paper_case.json").read_text())
    assert [t["position"] for t in shipped] == [t["position"] for t in paper["task_locations"]]
    # a design's URDF: its TSLs are met within the spec's tolerance, so ik meets them by default
    out = paper_cli.out  # the session's one `modsynth design examples/paper_case.json` (read only)
    assert paper_cli.returncode == 0, paper_cli.stderr[-2000:]
    res = modsynth("ik", str(out / "robot.urdf"), "--targets", str(ROOT / "examples" / "targets.json"))
    assert res.returncode == 0, res.stdout + res.stderr
    assert all(s["ok"] and s["position_error"] <= 0.02 for s in json.loads(res.stdout)["solutions"])
    # a target's own tolerance wins over the default: 3 m off, allowed 4 m
    far = tmp_path / "far.json"
    far.write_text(json.dumps([{"position": [4.0, 0.0, 0.0], "position_tolerance": 4.0}]))
    res = modsynth("ik", str(out / "robot.urdf"), "--targets", str(far))
    assert res.returncode == 0 and json.loads(res.stdout)["solutions"][0]["ok"], res.stdout


# ---- 2. job message, ETA, monotone stage and progress ---------------------------------


def test_stored_progress_never_goes_back_and_the_end_is_final(db_url: str) -> None:  # noqa: F811
    from modsynth.worker.kinds import overall
    from modsynth.worker.runner import Lease

    store = Store.open(db_url)
    try:
        d, _ = store.create_design(TINY_SPEC, 3)
        job = store.claim("w", 30)
        lease = Lease(store, job, Settings(), lambda: False, lambda: None)
        lease.report("search", 0.5, "dof 2: start 1/2")
        lease.report("planning", 0.5, "re-planning for HHL (least energy)")
        lease.report("search", 0.9, "dof 3: start 1/64")  # an earlier stage's report arriving late
        half = overall("design", "planning", 0.5)  # the planning stage's half (worker/kinds.py)
        assert (lease.stage, lease.progress, lease.message) == ("planning", half, "dof 3: start 1/64")
        assert lease.eta_s is not None and lease.eta_s >= 0
        assert store.heartbeat(job, lease.stage, lease.progress, 30, lease.message, lease.eta_s).held
        store.heartbeat(job, "planning", 0.2, 30, "late report", 9.0)  # an older value arriving late
        j = store.get_job(job.id)
        assert (j.stage, j.progress, j.message) == ("planning", half, "late report")
        assert store.finish(job, {"status": "succeeded", "dof": 2}, {}, stage="planning",
                            message="succeeded: dof 2")
        j = store.get_job(job.id)
        assert (j.status.value, j.stage, j.progress, j.eta_s, j.message) == ("succeeded", "planning", 1.0, 0.0,
                                                                              "succeeded: dof 2")
    finally:
        store.close()


def test_an_older_database_gains_the_new_columns(tmp_path: Path) -> None:
    import sqlite3

    db = tmp_path / "old.db"
    Store.open(f"sqlite:///{db}").close()
    with sqlite3.connect(db) as c:  # the jobs table as it was before message/eta_s
        c.execute("ALTER TABLE jobs DROP COLUMN message")
        c.execute("ALTER TABLE jobs DROP COLUMN eta_s")
    store = Store.open(f"sqlite:///{db}")
    try:
        d, _ = store.create_design(TINY_SPEC, 3)
        assert store.get_job(d.job.id).message is None
    finally:
        store.close()


# ---- 5. the CLI -----------------------------------------------------------------------


def test_version_and_help_text_for_every_command_and_option() -> None:
    from modsynth.service import __version__

    res = modsynth("--version")
    assert res.returncode == 0 and res.stdout.strip() == f"modsynth {__version__}"
    top = modsynth("--help").stdout
    assert "``" not in top and ":mod:" not in top and "design" in top and "serve" in top
    parser = build_parser()
    subs = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    for name, sub in subs.choices.items():
        for action in sub._actions:
            assert action.help, f"modsynth {name} {action.option_strings or action.dest}: no help text"
        text = sub.format_help()
        assert "``" not in text and ":func:" not in text, name
    design = modsynth("design", "--help").stdout
    for word in ("result.json", "robot.urdf", "robot.srdf", "bom.json", "bom.csv", "paths.json",
                 "exit codes", "130"):
        assert word in design, word
    assert "exit codes" in modsynth("ik", "--help").stdout
    serve = modsynth("serve", "--help").stdout
    assert "address to bind" in serve and "TCP port" in serve


def test_infeasible_summary_gives_the_reason_not_dof_none(tmp_path: Path) -> None:
    spec = tmp_path / "far.json"
    spec.write_text(json.dumps({"task_locations": [{"position": [10.0, 0, 0]}]}))
    res = modsynth("design", str(spec), "--out", str(tmp_path / "out"), "--quiet")
    assert res.returncode == 1
    assert "dof=None" not in res.stderr and res.stderr.startswith("infeasible: ") and "10.000 m" in res.stderr


@pytest.mark.parametrize("sig, rc_expected, said", [(signal.SIGINT, 130, "interrupted"),
                                                   (signal.SIGTERM, 143, "terminated")])  # issue 25, item 6
def test_ctrl_c_and_sigterm_exit_with_one_line_and_write_nothing(tmp_path: Path, sig, rc_expected, said) -> None:
    spec = tmp_path / "medium.json"
    spec.write_text(json.dumps(MEDIUM))
    out = tmp_path / "out"
    # as a terminal's foreground job: Ctrl-C's SIGINT at its default (a parent that ignores it,
    # such as a CI script started in the background, would pass SIG_IGN on, and Python then
    # leaves SIGINT ignored)
    proc = subprocess.Popen([sys.executable, "-m", "modsynth.worker.cli", "design", str(spec), "--out", str(out)],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        first = proc.stderr.readline()  # a progress line: the run is under way
        assert first.startswith("[search"), first
        assert [p for p in tmp_path.iterdir() if p.name.endswith(".partial")]  # the staging folder exists
        proc.send_signal(sig)
        rest = proc.stderr.read()
        rc = proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    lines = [ln for ln in rest.splitlines() if not ln.startswith("[")]
    assert rc == rc_expected and lines == [f"{said}: modsynth design stopped, nothing written"], rest[-2000:]
    assert not out.exists() and list(tmp_path.iterdir()) == [spec]  # no half-written or staging directory


def test_outputs_replace_an_earlier_run_only_at_the_end(tmp_path: Path) -> None:
    out = tmp_path / "out"
    out.mkdir()
    (out / "result.json").write_text("{}")
    (out / "keep.txt").write_text("mine")
    spec = tmp_path / "tiny.json"
    spec.write_text(json.dumps(TINY_SPEC))
    assert modsynth("design", str(spec), "--out", str(out), "--quiet").returncode == 0
    assert json.loads((out / "result.json").read_text())["status"] == "succeeded"
    assert (out / "keep.txt").read_text() == "mine"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out", "tiny.json"]


# ---- 6. the API -----------------------------------------------------------------------


@pytest.fixture
def client(tmp_path: Path):
    with TestClient(create_app(Settings(data_dir=tmp_path))) as c:
        yield c


def test_designs_filter_by_status_and_name_and_refuse_unknown_parameters(client: TestClient) -> None:
    a = client.post("/designs", json={**TINY_SPEC, "name": "Gripper cell A"}).json()
    b = client.post("/designs", json={**TINY_SPEC, "name": "welding_100%"}).json()
    client.post(a["links"]["cancel"])
    page = client.get("/designs?status=cancelled").json()
    assert [i["id"] for i in page["items"]] == [a["id"]] and page["total"] == 1
    assert client.get("/designs?status=failed").json() == {"items": [], "total": 0, "limit": 20, "offset": 0,
                                                         "next": None}
    assert [i["id"] for i in client.get("/designs?name=gripper").json()["items"]] == [a["id"]]
    assert [i["id"] for i in client.get("/designs", params={"name": "_100%"}).json()["items"]] == [b["id"]]
    assert client.get("/designs", params={"name": "g_i"}).json()["total"] == 0  # _ is not a wildcard
    assert client.get("/designs?status=queued&name=cell").json()["total"] == 0
    page = client.get("/designs?limit=1&status=queued").json()
    assert page["next"] is None and page["total"] == 1
    r = client.get("/designs?stauts=failed")
    assert r.status_code == 422 and r.json()["fields"] == [{"field": "stauts", "message": "unknown query parameter"}]
    assert client.get(f"/jobs/{a['job_id']}?verbose=1").status_code == 422
    assert client.get("/designs?status=done").status_code == 422


def test_spec_as_submitted_location_and_not_found(client: TestClient) -> None:
    body = {**TINY_SPEC, "description": "a first try"}
    r = client.post("/designs", json=body)
    assert r.status_code == 202 and r.headers["location"] == f"/designs/{r.json()['id']}"
    spec = client.get(r.json()["links"]["spec"]).json()
    assert spec == TaskSpec.model_validate(body).model_dump(mode="json") and spec["description"] == "a first try"
    again = client.post("/designs", json=spec)  # the spec read back is a valid submission
    assert again.status_code == 202
    for path in ("spec", "result", "artifacts.zip", "urdf", "bom?format=csv"):
        r = client.get(f"/designs/0000/{path}")
        assert r.status_code == 404 and r.json()["code"] == "not_found", path
    r = client.get(f"/designs/{again.json()['id']}/result")
    assert r.status_code == 404 and r.json()["code"] == "artifact_not_available" and "queued" in r.json()["message"]


# ---- 7. formats -----------------------------------------------------------------------


def test_bom_numbers_are_rounded_to_mm_and_gram_and_csv_says_yes_or_no() -> None:
    from tests.modules_helpers import paper_spec, table2_synthesis
    from modsynth.engine.composition import compose

    _, files = compose(prepare_task(paper_spec()), table2_synthesis())
    rows = list(csv.DictReader(io.StringIO(files["bom.csv"])))
    assert {r["mass_assumed"] for r in rows} == {"yes", "no"}
    for r in rows:
        for col in ("unit_mass_kg", "total_mass_kg", "length_m"):
            if r[col]:
                assert len(r[col].split(".")[1]) == 3, (col, r[col])  # mm / g
    doc = json.loads(files["bom.json"])
    for p in doc["parts"]:
        for key in ("unit_mass_kg", "total_mass_kg", "length_m"):
            if p[key] is not None:
                assert p[key] == round(p[key], 3), (key, p[key])
        assert p["total_mass_kg"] == round(p["quantity"] * p["unit_mass_kg"], 3)
    assert doc["total_mass_kg"] == round(doc["total_mass_kg"], 3)


def test_openapi_types_result_bom_and_paths_and_has_request_examples() -> None:
    doc = create_app(Settings()).openapi()
    paths, schemas = doc["paths"], doc["components"]["schemas"]

    def json_schema(path: str) -> dict:
        return paths[path]["get"]["responses"]["200"]["content"]["application/json"]["schema"]

    assert json_schema("/designs/{design_id}/bom") == {"$ref": "#/components/schemas/BomDoc"}
    assert json_schema("/designs/{design_id}/paths") == {"$ref": "#/components/schemas/PathsDoc"}
    assert json_schema("/designs/{design_id}/result") == {"$ref": "#/components/schemas/ResultDoc"}
    result = schemas["DesignView"]["properties"]["result"]
    assert {"$ref": "#/components/schemas/ResultDoc"} in result["anyOf"]
    assert {"dof", "dh", "as_built", "modules", "planning"} <= set(schemas["ResultDoc"]["properties"])
    assert "wrapped" in schemas["PathSegment"]["description"]  # how joint values are wrapped
    for name in ("ResultDoc", "BomDoc", "PathsDoc"):  # response examples, valid by their own schema
        from modsynth.service import schemas as models

        assert schemas[name]["examples"] and all(getattr(models, name).model_validate(e)
                                                 for e in schemas[name]["examples"])
    body = paths["/designs"]["post"]["requestBody"]["content"]["application/json"]
    assert body["examples"] and all(TaskSpec.model_validate(e["value"]) for e in body["examples"].values())
    assert {"message", "eta_s"} <= set(schemas["JobView"]["properties"])


def test_a_real_result_and_paths_validate_against_their_schemas(tmp_path: Path) -> None:
    from modsynth.service.schemas import BomDoc, PathsDoc, ResultDoc

    out = tmp_path / "out"
    spec = tmp_path / "tiny.json"
    spec.write_text(json.dumps(TINY_SPEC))
    assert modsynth("design", str(spec), "--out", str(out), "--quiet").returncode == 0
    result = json.loads((out / "result.json").read_text())
    assert ResultDoc.model_validate(result).model_dump(by_alias=True, exclude_unset=True) == result
    paths = json.loads((out / "paths.json").read_text())
    assert PathsDoc.model_validate(paths).model_dump(by_alias=True, exclude_unset=True) == paths
    BomDoc.model_validate_json((out / "bom.json").read_text())


def test_a_job_cancelled_while_queued_logs_its_end(client: TestClient, caplog: pytest.LogCaptureFixture) -> None:
    d = client.post("/designs", json=TINY_SPEC).json()
    with caplog.at_level("INFO", logger="modsynth.api"):
        client.post(d["links"]["cancel"])
        client.post(d["links"]["cancel"])  # idempotent: one end, one line
    lines = [r.getMessage() for r in caplog.records if r.name == "modsynth.api"]
    assert len(lines) == 1 and lines[0].startswith(f"job {d['job_id']} ended: cancelled while queued after ")
