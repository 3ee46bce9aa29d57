"""End to end, real processes (``modsynth serve --workers 2``) on SQLite and PostgreSQL: the
paper-case design is re-planned for new targets (``POST /designs/{id}/plans``) and re-mapped to
other catalogs (``POST /designs/{id}/mappings``); every answer is re-checked independently
(own DH FK and FCL, yourdfpy and pinocchio on the downloaded URDF)."""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import yourdfpy

from modsynth.engine.spec import TaskSpec
from tests.modules_helpers import dh_chain, pin_q
from tests.planning_reference import base_pose, clearances, obstacle_objects
from tests.service_harness import SMALL_SPEC, cluster_factory, pg_url, JOB_WAIT_S  # noqa: F401

DONE = {"succeeded", "infeasible", "failed", "cancelled"}
HEAVY_ONLY = {"name": "heavy only", "actuators": {"L": None}}
#: one 0.5 m link module per length: every length snaps to 0 or 0.5 m
LONG_LINKS = {"name": "0.5 m links only", "links": {"max_in_series": 1, "parallel": {"lengths_m": [0.5]},
                                                    "perpendicular": {"lengths_m": [0.5]}}}
CLEAR_M = 0.05  # targets come from configurations whose link boxes clear every obstacle by this
DENSE_RAD = math.radians(0.5)  # the test's own interpolation step between path points


def _dh(rows: list[dict]) -> np.ndarray:
    return np.array([[r["a"], r["alpha"], r["d"]] for r in rows])


def fk_targets(dh: np.ndarray, spec: TaskSpec, count: int, seed: int = 7) -> tuple[list[dict], np.ndarray]:
    """``count`` task locations from FK of the arm at random joint values (own DH chain) whose
    configurations clear the obstacles by CLEAR_M and themselves by the margin, >= 0.1 m apart."""
    rng = np.random.default_rng(seed)
    base, obstacles = base_pose(spec), obstacle_objects(spec)
    lo, hi = spec.bounds.theta
    points, qs = [], []
    while len(points) < count:
        q = rng.uniform(lo, hi, len(dh))
        tip = dh_chain(dh, q, base)[-1][:3, 3]
        obst, selfc = clearances(dh, q, base, spec.link_width, obstacles)
        if obst >= CLEAR_M and selfc >= spec.safety_margin and all(np.linalg.norm(tip - p) > 0.1 for p in points):
            points.append(tip)
            qs.append(q)
    return [{"position": p.tolist()} for p in points], np.array(qs)


def densified(q: np.ndarray, step: float) -> np.ndarray:
    """The test's own interpolation of a polyline (K, n): every joint step <= ``step``."""
    out = [q[:1]]
    for a, b in zip(q[:-1], q[1:]):
        k = max(1, int(np.ceil(np.max(np.abs(b - a)) / step)))
        out.append(a + np.arange(1, k + 1)[:, None] / k * (b - a))
    return np.vstack(out)


def check_plan_paths(paths: dict, plan: dict, targets: list[dict], dh: np.ndarray, spec: TaskSpec) -> int:
    """Every planned segment starts and ends at its TSLs (own FK), and every path point and every
    state between them (own interpolation, <= 0.5 deg) is collision-free (own FCL); the points
    clear by the safety margin.  Returns the number of states checked."""
    base, obstacles = base_pose(spec), obstacle_objects(spec)
    tol = spec.position_tolerance
    checked = 0
    planned = [s for s in plan["planning"]["segments"] if s["ok"]]
    by_pair = {(g["from"], g["to"]): g for g in paths["segments"]}
    for s in planned:
        g = by_pair[(s["from"], s["to"])]
        q = np.array([p["q"] for p in g["points"]])
        t = np.array([p["t"] for p in g["points"]])
        assert t[0] == 0.0 and np.all(np.diff(t) > 0) and t[-1] == s["duration_s"]
        for end, k in ((q[0], g["from"]), (q[-1], g["to"])):
            tip = dh_chain(dh, end, base)[-1][:3, 3]
            assert np.linalg.norm(tip - np.array(targets[k]["position"])) <= tol + 1e-9, (k, tip)
        for qi in q:
            obst, selfc = clearances(dh, qi, base, spec.link_width, obstacles)
            assert min(obst, selfc) >= spec.safety_margin - 1e-9, (qi, obst, selfc)
        dense = densified(q, DENSE_RAD)
        for qi in dense:
            obst, selfc = clearances(dh, qi, base, spec.link_width, obstacles)
            assert min(obst, selfc) > 0.0, (qi, obst, selfc)
        checked += len(dense)
        assert s["dense_check"]["ok"] and s["dense_check"]["states"] >= len(q)
    return checked


def wait_done(c, job_id: str) -> dict:
    return c.wait_status(job_id, DONE, JOB_WAIT_S)


def check_heavy_revision(c, rev: dict, parent_id: str, spec: TaskSpec, tmp: Path) -> None:
    """An all-Heavy sequence; pinocchio's gravity torques of the revision's URDF at the as-built
    TSL joint values equal the reported ones and stay within the Heavy nominal torque; the URDF
    (yourdfpy) reaches every TSL and the as-built arm clears the obstacles (own FCL)."""
    result = rev["result"]
    assert rev["status"] == "succeeded", result["reason"]
    assert rev["revision_of"] == parent_id and result["revision"]["of"] == parent_id
    mods = result["modules"]
    assert set(mods["selected"]) == {"H"} and all(u.startswith("H") for u in mods["units"]), mods["units"]
    assert all(ch["ok"] for ch in result["checks"].values()), result["checks"]
    urdf = c.http.get(f"/designs/{rev['id']}/urdf").text
    path = tmp / f"{rev['id']}.urdf"
    path.write_text(urdf)
    model = pin.buildModelFromUrdf(str(path))
    data = model.createData()
    model.gravity.linear = np.array([0.0, 0.0, -9.81])
    sel = next(x for x in mods["combinations"] if x["variants"] == mods["selected"])
    nominal = c.http.get("/modules").json()["actuators"]["H"]["nominal_torque_nm"]
    built = result["as_built"]
    dh = _dh(built["dh"])
    robot = yourdfpy.URDF.load(str(path), load_meshes=False, build_collision_scene_graph=False)
    base, obstacles = base_pose(spec), obstacle_objects(spec)
    pos_tol, _ = spec.tolerances()
    for q, tau, tsl, tol in zip(built["joint_values"], sel["torques_nm"], spec.task_locations, pos_tol):
        g = pin.computeGeneralizedGravity(model, data, pin_q(model, q))
        np.testing.assert_allclose(g, tau, atol=1e-6)
        assert np.all(np.abs(g) <= nominal)
        robot.update_cfg(np.asarray(q))
        tip = robot.get_transform("tool", "world")[:3, 3]
        assert np.linalg.norm(tip - np.asarray(tsl.position)) <= tol + 1e-9
        obst, selfc = clearances(dh, np.asarray(q), base, spec.link_width, obstacles)
        assert min(obst, selfc) >= spec.safety_margin - 1e-9
    bom = json.loads(c.http.get(f"/designs/{rev['id']}/bom?format=json").text)
    assert bom["variants"] == mods["selected"]
    assert {"robot.urdf", "robot.srdf", "bom.json", "bom.csv", "paths.json"} <= set(rev["artifacts"])


def run_revisions(c) -> None:
    """Plans and mappings of a succeeded design (a small one: what is checked is the revisions)."""
    spec = TaskSpec.model_validate(SMALL_SPEC)
    accepted = c.submit(SMALL_SPEC)
    assert wait_done(c, accepted["job_id"])["status"] == "succeeded", c.logs()
    design = c.http.get(f"/designs/{accepted['id']}").json()
    dh = _dh(design["result"]["as_built"]["dh"])
    reachable, _ = fk_targets(dh, spec, 3)
    unreachable = {"position": [2.0, 0.0, 0.3]}  # beyond the arm's reach
    with_one_out = [reachable[0], unreachable, reachable[1]]
    posts = {"plan": c.http.post(f"/designs/{accepted['id']}/plans", json={"task_locations": reachable}),
             "plan_out": c.http.post(f"/designs/{accepted['id']}/plans", json={"task_locations": with_one_out}),
             "heavy": c.http.post(f"/designs/{accepted['id']}/mappings", json={"catalog": HEAVY_ONLY}),
             "long": c.http.post(f"/designs/{accepted['id']}/mappings", json={"catalog": LONG_LINKS})}
    assert all(r.status_code == 202 for r in posts.values()), {k: r.text for k, r in posts.items()}
    acc = {k: r.json() for k, r in posts.items()}
    jobs = {k: wait_done(c, a["job_id"]) for k, a in acc.items()}
    assert {k: j["kind"] for k, j in jobs.items()} == {"plan": "planning", "plan_out": "planning",
                                                       "heavy": "mapping", "long": "mapping"}
    assert jobs["plan"]["plan_id"] == acc["plan"]["id"] and jobs["plan"]["attempts"] == 1

    plan = c.http.get(f"/plans/{acc['plan']['id']}").json()
    assert plan["status"] == "succeeded", (plan["result"], c.logs())
    result = plan["result"]
    assert result["unreachable"] == [] and all(t["reachable"] for t in result["targets"])
    assert [(s["from"], s["to"], s["ok"]) for s in result["planning"]["segments"]] == [(0, 1, True), (1, 2, True)]
    paths = c.http.get(acc["plan"]["links"]["paths"])
    assert paths.status_code == 200 and f'filename="{acc["plan"]["id"]}-paths.json"' in paths.headers["content-disposition"]
    assert check_plan_paths(paths.json(), result, reachable, dh, spec) > 100

    out = c.http.get(f"/plans/{acc['plan_out']['id']}").json()
    assert out["status"] == "infeasible" and out["job"]["status"] == "infeasible"
    res = out["result"]
    assert res["unreachable"] == [1] and [t["reachable"] for t in res["targets"]] == [True, False, True]
    assert "beyond the arm's reach" in res["targets"][1]["reason"] and "TSL 1 unreachable" in res["reason"]
    assert [s["reason"] for s in res["planning"]["segments"]] == ["not planned: TSL 1 is unreachable"] * 2
    after = c.http.get(f"/designs/{accepted['id']}").json()
    assert after["result"] == design["result"] and after["artifacts"] == design["artifacts"]  # the arm is unchanged

    heavy = c.http.get(f"/designs/{acc['heavy']['id']}").json()
    check_heavy_revision(c, heavy, accepted["id"], spec, c.tmp)

    long = c.http.get(f"/designs/{acc['long']['id']}").json()
    assert long["status"] == "infeasible" and long["revision_of"] == accepted["id"]
    checks = long["result"]["checks"]
    assert not checks["reach"]["ok"] and "position error" in checks["reach"]["reason"]
    assert "does not meet the task" in long["result"]["reason"] and "reach check fails" in long["result"]["reason"]
    assert long["job"]["error"] == long["result"]["reason"]


def test_plans_and_mappings_end_to_end_on_sqlite(cluster_factory, tmp_path: Path) -> None:  # noqa: F811
    c = cluster_factory(f"sqlite:///{tmp_path / 'rev.db'}")
    c.start_api(workers=2)
    run_revisions(c)


def test_plans_and_mappings_end_to_end_on_postgresql(cluster_factory, pg_url: str) -> None:  # noqa: F811
    c = cluster_factory(pg_url)
    c.start_api(workers=2)
    run_revisions(c)
