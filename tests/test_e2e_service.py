"""End to end with real processes: ``modsynth serve --workers 2`` (uvicorn + 2 worker
processes) on a temporary SQLite file, and on PostgreSQL; the paper case is submitted over
HTTP, polled to success, and every artifact the pipeline produced is downloaded and checked."""
from __future__ import annotations

import csv
import io
import json
import re
import subprocess
from pathlib import Path

import numpy as np
import yourdfpy

from modsynth.engine.spec import TaskSpec
from tests.planning_reference import base_pose, clearances, obstacle_objects
from tests.srdf_reference import check_srdf
from tests.service_harness import JOB_WAIT_S, PAPER_SPEC, cluster_factory, pg_url, pid_alive, wait_for  # noqa: F401
from tests.modules_helpers import dh_chain
from tests.test_urdf import ensure_check_urdf

DOWNLOADS = {"robot.urdf": ("/urdf", "application/xml"), "robot.srdf": ("/srdf", "application/xml"),
             "bom.json": ("/bom?format=json", "application/json"),
             "bom.csv": ("/bom?format=csv", "text/csv"), "paths.json": ("/paths", "application/json")}


def check_result(result: dict) -> None:
    """Re-check the stored result independently: DH forward kinematics reach every TSL."""
    spec = TaskSpec.model_validate(PAPER_SPEC)
    assert result["status"] == "succeeded" and result["dof"] == len(result["dh"])
    dh = np.array([[p["a"], p["alpha"], p["d"]] for p in result["dh"]])
    theta = np.array(result["joint_values"])
    base = base_pose(spec)  # the tests' own pose and DH chain, not the engine's
    tips = np.array([dh_chain(dh, q, base)[-1][:3, 3] for q in theta])
    targets = np.array([t.position for t in spec.task_locations])
    pos_tol, _ = spec.tolerances()
    errors = np.linalg.norm(tips - targets, axis=1)
    assert np.all(errors <= np.array(pos_tol) + 1e-9), errors
    np.testing.assert_allclose(errors, [e["position"] for e in result["tsl_errors"]], atol=1e-6)
    assert result["min_obstacle_clearance"] >= spec.safety_margin - 1e-9


def check_urdf_reaches(text: str, result: dict, tmp: Path) -> None:
    """yourdfpy FK of the downloaded URDF at the as-built joint values reaches every TSL."""
    path = tmp / "robot.urdf"
    path.write_text(text)
    proc = subprocess.run([ensure_check_urdf(), str(path)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    robot = yourdfpy.URDF.load(str(path), load_meshes=False, build_scene_graph=True)
    built = result["as_built"]
    assert len(robot.actuated_joint_names) == len(built["dh"])
    spec = TaskSpec.model_validate(PAPER_SPEC)
    pos_tol, _ = spec.tolerances()
    for q, tsl, tol, err in zip(built["joint_values"], spec.task_locations, pos_tol, built["tsl_errors"]):
        robot.update_cfg(np.asarray(q))
        tip = robot.get_transform("tool", robot.base_link)[:3, 3]
        miss = np.linalg.norm(tip - np.asarray(tsl.position))
        assert miss <= tol + 1e-9
        np.testing.assert_allclose(miss, err["position"], atol=1e-6)


def check_bom(bom_json: str, bom_csv: str, result: dict) -> None:
    """The two BOM formats list the same parts, and the masses add up to the selection's."""
    doc = json.loads(bom_json)
    rows = list(csv.DictReader(io.StringIO(bom_csv)))
    assert [(r["part"], int(r["quantity"])) for r in rows] == [(p["part"], p["quantity"]) for p in doc["parts"]]
    total = sum(float(r["total_mass_kg"]) for r in rows)
    grams = 0.0005 * (len(rows) + 1)  # every row and the total are rounded to the gram
    np.testing.assert_allclose(total, doc["total_mass_kg"], atol=grams)
    modules = result["modules"]
    chosen = [c for c in modules["combinations"] if c["variants"] == modules["selected"]]
    np.testing.assert_allclose(doc["total_mass_kg"], chosen[0]["mass_kg"], atol=0.0005)
    assert doc["variants"] == modules["selected"]


def check_paths(text: str, result: dict) -> None:
    """Each segment runs from its TSL's joint values to the next's, in time order, and its
    points clear the obstacles by the safety margin (reference FK + FCL of the tests)."""
    spec = TaskSpec.model_validate(PAPER_SPEC)
    built = result["as_built"]
    dh = np.array([[r["a"], r["alpha"], r["d"]] for r in built["dh"]])
    Q = np.array(result["planning"]["joint_values"])
    base, obstacles = base_pose(spec), obstacle_objects(spec)
    segments = json.loads(text)["segments"]
    assert [(g["from"], g["to"]) for g in segments] == [(k, k + 1) for k in range(len(Q) - 1)]
    for g in segments:
        t = np.array([p["t"] for p in g["points"]])
        q = np.array([p["q"] for p in g["points"]])
        np.testing.assert_allclose(q[0], Q[g["from"]], atol=1e-9)
        turns = (q[-1] - Q[g["to"]]) / (2 * np.pi)  # continuous joints may end whole turns away
        np.testing.assert_allclose(turns, np.round(turns), atol=1e-9)
        # ... and say so: the joints that do are listed (paths.json and result.json)
        wrapped = [n for n, k in zip(g["joint_names"], np.round(turns)) if k != 0]
        assert g.get("wrapped_joints", []) == wrapped
        assert result["planning"]["segments"][g["from"]]["wrapped_joints"] == wrapped
        assert t[0] == 0.0 and np.all(np.diff(t) > 0)
        for qi in q:  # every point
            obst, selfc = clearances(dh, qi, base, spec.link_width, obstacles)
            assert min(obst, selfc) >= spec.safety_margin - 1e-9, (qi, obst, selfc)


def stop_serve(c, worker_id: str) -> None:
    """SIGTERM to ``serve`` stops the API and its worker processes, exit code 0."""
    pid = int(worker_id.rsplit(":", 1)[1])
    assert pid_alive(pid)
    c.stop_api()
    assert c.api.returncode == 0, c.logs()
    wait_for(lambda: not pid_alive(pid), 30, f"worker {pid} to exit with serve")


from modsynth.engine.pipeline import STAGES  # noqa: E402


def watch_job(c, job_id: str, timeout: float) -> list[dict]:
    """Every distinct (status, stage, progress, message) the job shows until it ends."""
    seen: list[dict] = []

    def done() -> bool:
        j = c.job(job_id)
        if not seen or [j[k] for k in ("status", "stage", "progress", "message")] != \
                [seen[-1][k] for k in ("status", "stage", "progress", "message")]:
            seen.append(j)
        return j["status"] not in ("queued", "running")
    wait_for(done, timeout, f"job {job_id} to end", every=0.05)
    return seen


def check_job_progress(seen: list[dict]) -> None:
    """Stage and progress never go back; a running job says what it does and when it
    expects to end; the succeeded job ends at ("planning", 1.0) with its summary."""
    running = [j for j in seen if j["status"] == "running" and j["stage"] is not None]
    assert running, seen
    stages = [STAGES.index(j["stage"]) for j in running]
    progress = [j["progress"] for j in running]
    assert stages == sorted(stages) and progress == sorted(progress), [(j["stage"], j["progress"]) for j in seen]
    assert all(j["message"] for j in running)
    assert any(j["eta_s"] is not None and j["eta_s"] >= 0 for j in running), running
    last = seen[-1]
    assert (last["status"], last["stage"], last["progress"], last["eta_s"]) == ("succeeded", "planning", 1.0, 0.0)
    assert last["message"].startswith("succeeded: dof ")


def run_paper_case(c) -> dict:
    r = c.http.post("/designs", json=PAPER_SPEC)
    assert r.status_code == 202 and r.headers["location"] == f"/designs/{r.json()['id']}", r.headers
    accepted = r.json()
    assert accepted["status"] == "queued"
    seen = watch_job(c, accepted["job_id"], JOB_WAIT_S)
    job = seen[-1]
    assert job["status"] == "succeeded", (job, c.logs())
    assert job["attempts"] == 1 and job["progress"] == 1.0 and job["error"] is None
    check_job_progress(seen)
    design = c.http.get(accepted["links"]["design"]).json()
    check_result(design["result"])
    assert set(design["artifacts"]) == set(DOWNLOADS), design["artifacts"]  # every stage ran
    files = {}
    for name in DOWNLOADS:
        path, media = DOWNLOADS[name]
        r = c.http.get(f"/designs/{accepted['id']}{path}")
        assert r.status_code == 200 and r.headers["content-type"].startswith(media)
        assert f'filename="paper-case-3tsl-10-cubes-{name}"' in r.headers["content-disposition"]
        files[name] = r.text
    result = design["result"]
    check_downloads(c, accepted, design, files)
    check_urdf_reaches(files["robot.urdf"], result, c.tmp)
    check_bom(files["bom.json"], files["bom.csv"], result)
    check_paths(files["paths.json"], result)
    spec = TaskSpec.model_validate(PAPER_SPEC)
    check_srdf(files["robot.srdf"], files["robot.urdf"], np.array(result["planning"]["joint_values"]),
               tuple(spec.bounds.theta), spec.seed, c.tmp)
    return design


def check_downloads(c, accepted: dict, design: dict, files: dict) -> None:
    """result.json, the spec as submitted and one ZIP of everything; the job's end is logged."""
    import zipfile

    links = accepted["links"]
    r = c.http.get(links["result"])
    assert r.status_code == 200 and r.json() == design["result"]
    assert 'filename="paper-case-3tsl-10-cubes-result.json"' in r.headers["content-disposition"]
    spec = c.http.get(links["spec"]).json()
    assert spec == TaskSpec.model_validate(PAPER_SPEC).model_dump(mode="json")
    assert spec["description"] == PAPER_SPEC["description"]
    r = c.http.get(links["artifacts_zip"])
    assert r.status_code == 200 and r.headers["content-type"] == "application/zip"
    with zipfile.ZipFile(io.BytesIO(r.content)) as z:
        names = set(z.namelist())  # what `modsynth design --out` writes (tests/test_readme.py compares the two)
        assert {"result.json", "spec.json", "viewer.html", *files} <= names
        assert {n for n in names - {"result.json", "spec.json", "viewer.html", *files}} == \
            {f"plots/{n}.png" for n in ("joints", "torques", "clearance", "search", "candidates")}
        assert json.loads(z.read("spec.json")) == spec
        assert json.loads(z.read("result.json")) == design["result"]
        assert all(z.read(name).decode() == text for name, text in files.items())
    job_id = accepted["job_id"]

    def log_text() -> str:
        return "".join(p.read_text(errors="replace") for p in c.tmp.glob("*.log"))
    ended = re.compile(rf"job {job_id} ended: succeeded after \d+\.\d s")
    logs = wait_for(lambda: (t := log_text()) and ended.search(t) and t, 10, "the job's end in the log")
    assert f"job {job_id} started: design {accepted['id']}, attempt 1" in logs


def test_paper_case_end_to_end_on_sqlite(cluster_factory, tmp_path: Path) -> None:  # noqa: F811
    c = cluster_factory(f"sqlite:///{tmp_path / 'e2e.db'}")
    c.start_api(workers=2)
    design = run_paper_case(c)
    from modsynth.service.store import Store

    store = Store.open(f"sqlite:///{tmp_path / 'e2e.db'}")
    try:
        worker_id = store.get_job(design["job"]["id"]).worker_id
    finally:
        store.close()
    stop_serve(c, worker_id)


def test_paper_case_end_to_end_on_postgresql(cluster_factory, pg_url: str) -> None:  # noqa: F811
    c = cluster_factory(pg_url)
    c.start_api(workers=2)
    run_paper_case(c)
