"""Richer TSL tolerances: per-axis position intervals in a tolerance frame and a tool axis
within an angle of a direction with the roll free (engine/tolerance.py).

The headline: a task whose tool poses come from a buildable 2-DoF arm, each with a
random extra roll about the tool axis, needs 3 joints as full poses but 2 with the roll
free; both designs do the whole job, re-checked from their URDF by pinocchio's FK
(tests/job_reference.py, which reads the tolerances from the spec's JSON itself).
"""
import json
import math
import subprocess
import sys

import numpy as np
import pytest
import yourdfpy
from fastapi.testclient import TestClient
from pydantic import ValidationError

from modsynth.service.app import create_app
from modsynth.service.settings import Settings
from modsynth.engine.spec import TaskSpec, format_validation_error
from tests.independent import _rpy
from tests.job_reference import Arm, recheck_job, tsl_misses
from tests.known_arm import rpy
from tests.service_harness import TINY_SPEC
from tests.witness import witness_task
from modsynth.engine.task import prepare_task
from modsynth.engine.motion.chain import Chain
from modsynth.engine.motion.ik import solve_ik
from modsynth.engine.synthesis.objective import Evaluator, make_problem, pack
from modsynth.engine.pipeline import run_design
from modsynth.engine.tolerance import tolerances_of

PAPER = json.load(open("examples/paper_case.json"))
INTERVALS = {"x": [-0.01, 0.01], "y": [-0.005, 0.01], "z": [-0.008, 0.008]}


def _rolled_tasks(seed: int = 0) -> tuple[dict, dict, np.ndarray]:
    """(full-pose spec, free-roll spec, dh (2, 3)) from a buildable 2-DoF witness arm: its
    tool poses with an extra roll of 0.5..pi rad about the tool axis; the free-roll spec
    keeps the axis (angle 0.0175 rad) and bounds the position per axis of the goal frame."""
    spec, dh, _ = witness_task(2, 3, seed)
    rng = np.random.default_rng(seed)
    full = spec.model_dump(mode="json")
    full["dof_candidates"] = [2, 3]
    free = json.loads(json.dumps(full))
    for a, b in zip(full["task_locations"], free["task_locations"]):
        r = rng.uniform(0.5, np.pi) * rng.choice([-1, 1])
        Rz = np.array([[np.cos(r), -np.sin(r), 0], [np.sin(r), np.cos(r), 0], [0, 0, 1]])
        a["orientation_rpy"] = b["orientation_rpy"] = rpy(_rpy(*a["orientation_rpy"]) @ Rz)
        b["tool_axis"] = {"angle": 0.0175}
        b["position_intervals"] = INTERVALS
    return full, free, dh


@pytest.fixture(scope="module")
def rolled():
    full, free = _rolled_tasks()[:2]
    return {name: (raw, run_design(TaskSpec.model_validate(raw))) for name, raw in (("full", full), ("free", free))}


def test_free_roll_needs_one_joint_fewer_than_full_pose(rolled, tmp_path):
    for name, dof in (("full", 3), ("free", 2)):
        raw, out = rolled[name]
        r = out.result
        assert r["status"] == "succeeded", (name, r["reason"])
        assert r["dof"] == dof, (name, r["search"])
        assert all(c["ok"] for c in r["checks"].values()), (name, r["checks"])
        assert [s["feasible"] for s in r["search"]] == ([False, True] if name == "full" else [True])
        (tmp_path / name).mkdir()
        recheck_job(raw, r, out.artifacts, tmp_path / name)  # pinocchio FK of robot.urdf, FCL, torque, motion


def test_free_roll_design_rechecked_from_its_urdf(rolled, tmp_path):
    """pinocchio's tool frame: the axis within its angle, the position within its
    intervals in the goal frame, and the roll really used (full pose missed)."""
    raw, out = rolled["free"]
    (tmp_path / "a").mkdir()
    arm = Arm(raw, out.artifacts["robot.urdf"], out.artifacts["robot.srdf"], tmp_path / "a")
    rolls = []
    for tsl, q in zip(raw["task_locations"], out.result["planning"]["joint_values"]):
        M = arm.tool_pose(q)
        goal = _rpy(*tsl["orientation_rpy"])
        assert math.acos(np.clip(M.rotation[:, 2] @ goal[:, 2], -1, 1)) <= 0.0175 + 1e-9
        u = goal.T @ (M.translation - np.asarray(tsl["position"]))
        assert all(INTERVALS[ax][0] - 1e-9 <= u[i] <= INTERVALS[ax][1] + 1e-9 for i, ax in enumerate("xyz")), u
        rolls.append(math.acos(np.clip((np.trace(goal.T @ M.rotation) - 1) / 2, -1, 1)))
    assert max(rolls) > 0.1, rolls  # a 2-DoF arm cannot also meet the rolls


def _mixed_spec() -> TaskSpec:
    """The paper case with one TSL of each tolerance kind."""
    tls = [{"position": [0.3, 0.0, 0.5], "orientation_rpy": [0.3, 1.2, -0.4], "tool_axis": {"angle": 0.05},
            "position_intervals": {"x": [-0.02, 0.01], "z": [0.0, 0.03]}},
           {"position": [0.3, 0.0, 0.3], "orientation_rpy": [0.0, 0.5, 0.2]},
           {"position": [0.1, 0.5, 0.5], "tool_axis": {"angle": 0.1, "direction": [0, 1, 1]},
            "position_intervals": {"y": [-0.01, 0.01], "frame_rpy": [0.2, 0.0, 0.7]}}]
    return TaskSpec.model_validate({**PAPER, "task_locations": tls})


def test_residual_jacobian_matches_finite_differences():
    spec = _mixed_spec()
    prob = make_problem(prepare_task(spec), 3)
    ev = Evaluator(prob)
    x = np.random.default_rng(1).uniform(prob.lo, prob.hi)
    r, J = ev.pose(x)
    h = 1e-6
    num = np.stack([(ev.residual(x + h * e) - ev.residual(x - h * e)) / (2 * h) for e in np.eye(len(x))], axis=1)
    np.testing.assert_allclose(J, num, atol=1e-5 * max(1.0, np.abs(num).max()))


def test_default_tolerances_keep_the_residual_of_before():
    """A spec without the new fields: (p - p_d) / tol_p and vec(R - R_d) / (sqrt 2 tol_o)."""
    spec = TaskSpec.model_validate({**PAPER, "task_locations": [
        {"position": [0.3, 0.0, 0.5], "orientation_rpy": [0.1, 0.2, 0.3], "orientation_tolerance": 0.03},
        {"position": [0.3, 0.0, 0.3], "position_tolerance": 0.02}]})
    prob = make_problem(prepare_task(spec), 3)
    ev = Evaluator(prob)
    x = np.random.default_rng(2).uniform(prob.lo, prob.hi)
    res = ev.residual(x)
    T = ev.frames[:, -1]
    R0 = _rpy(0.1, 0.2, 0.3)
    old = np.concatenate([(T[0, :3, 3] - [0.3, 0, 0.5]) / 0.01, (T[0, :3, :3] - R0).ravel() / (np.sqrt(2) * 0.03),
                          (T[1, :3, 3] - [0.3, 0, 0.3]) / 0.02, np.zeros(9)])
    np.testing.assert_allclose(res, old, atol=1e-12)


def test_checks_agree_with_the_independent_reading_of_the_spec():
    """engine.tolerance's verdict equals tests/job_reference.tsl_misses on random poses
    near each TSL (about half of them inside)."""
    spec = _mixed_spec()
    raw = spec.model_dump(mode="json")
    tol = tolerances_of(spec)
    rng = np.random.default_rng(3)
    agree = inside = 0
    for _ in range(300):
        T = np.tile(np.eye(4), (3, 1, 1))
        for k, tsl in enumerate(raw["task_locations"]):
            goal = _rpy(*(tsl["orientation_rpy"] or [0, 0, 0]))
            T[k, :3, 3] = np.asarray(tsl["position"]) + rng.normal(0, 0.007, 3)
            w = rng.normal(0, 0.025, 3) + [0, 0, rng.uniform(-3, 3)]  # a tilt and any roll
            T[k, :3, :3] = goal @ _rpy(*w)
        mine = tol.satisfied(T)
        ref = [not tsl_misses(raw, tsl, T[k, :3, 3], T[k, :3, :3]) for k, tsl in enumerate(raw["task_locations"])]
        agree += int(np.array_equal(mine, ref))
        inside += int(sum(ref))
    assert agree == 300 and 100 < inside < 800, (agree, inside)


def test_ik_meets_a_free_roll_that_no_full_pose_ik_meets():
    """A 2-DoF chain: its tool pose with an extra roll is out of reach as a full pose
    (TRAC-IK) but met with the roll free (the own solver), axis and intervals checked."""
    full, free, dh = _rolled_tasks(1)
    spec = TaskSpec.model_validate(free)
    chain = Chain.from_dh(dh, np.tile([-np.pi, np.pi], (2, 1)))
    tol = tolerances_of(spec)
    for k in range(len(spec.task_locations)):
        res = solve_ik(chain, tol.position[k], seed_q=np.zeros(2), tolerance=tol.at(k), time_budget_s=0.5)
        T = chain.fk(res.q)
        assert res.success and not tsl_misses(free, free["task_locations"][k], T[:3, 3], T[:3, :3])
        R = _rpy(*full["task_locations"][k]["orientation_rpy"])
        assert not solve_ik(chain, tol.position[k], R, position_tolerance=0.01, orientation_tolerance=0.0175,
                            time_budget_s=0.2).success


@pytest.mark.parametrize("tsl,field,text", [
    ({"tool_axis": {"angle": 0.1}}, "task_locations.0.tool_axis", "needs a direction or the TSL's orientation_rpy"),
    ({"tool_axis": {"angle": 0.1, "direction": [0, 0, 0]}}, "task_locations.0.tool_axis.direction", "non-zero"),
    ({"tool_axis": {"angle": 4.0, "direction": [0, 0, 1]}}, "task_locations.0.tool_axis.angle", "3.14"),
    ({"orientation_rpy": [0, 0, 0], "orientation_tolerance": 0.1, "tool_axis": {"angle": 0.1}},
     "task_locations.0.tool_axis", "either orientation_tolerance or tool_axis"),
    ({"position_intervals": {"x": [0.01, -0.01]}}, "task_locations.0.position_intervals.x", "lo < hi"),
    ({"position_intervals": {"frame_rpy": [0, 0, 0]}}, "task_locations.0.position_intervals.x", "at least one"),
    ({"position_tolerance": 0.01, "position_intervals": {"z": [-0.01, 0.01]}},
     "task_locations.0.position_intervals", "either position_tolerance or position_intervals"),
])
def test_bad_tolerance_names_the_field(tsl, field, text):
    with pytest.raises(ValidationError) as e:
        TaskSpec.model_validate({**PAPER, "task_locations": [{"position": [0.3, 0.0, 0.5], **tsl}]})
    msg = format_validation_error(e.value)
    assert msg.startswith(field + ": ") and text in msg, msg


def test_ik_cli_free_roll_targets_on_the_designed_urdf(rolled, tmp_path):
    """``modsynth ik`` (a real subprocess) on the 2-DoF design's robot.urdf: its TSLs with
    the roll free are solved (exit 0), as full poses they are not (exit 1); yourdfpy's FK
    re-checks the answers against the spec's text (tests/job_reference.tsl_misses)."""
    raw, out = rolled["free"]
    urdf = tmp_path / "robot.urdf"
    urdf.write_text(out.artifacts["robot.urdf"])
    free = raw["task_locations"]
    full = [{"position": t["position"], "orientation_rpy": t["orientation_rpy"]} for t in free]
    runs = {}
    for name, targets in (("free", free), ("full", full)):
        (tmp_path / f"{name}.json").write_text(json.dumps(targets))
        runs[name] = subprocess.run([sys.executable, "-m", "modsynth.worker.cli", "ik", str(urdf), "--targets",
                                     str(tmp_path / f"{name}.json"), "--budget", "0.3"],
                                    capture_output=True, text=True, timeout=120)
    assert runs["full"].returncode == 1, runs["full"].stderr
    assert runs["free"].returncode == 0, runs["free"].stderr
    robot = yourdfpy.URDF.load(str(urdf))
    names = [j.name for j in robot.robot.joints if j.type in ("revolute", "continuous")]
    for t, s in zip(free, json.loads(runs["free"].stdout)["solutions"]):
        robot.update_cfg(dict(zip(names, s["q"])))
        T = robot.get_transform("tool", "world")
        assert s["ok"] and not tsl_misses(raw, t, T[:3, 3], T[:3, :3]), s


def test_api_answers_422_naming_the_tolerance_field(tmp_path):
    """POST /designs (FastAPI over a real SQLite file): a tool axis without a direction on a
    position-only TSL is refused naming it; the same TSL with a direction is accepted."""
    tsl = {"position": [0.3, 0.0, 0.5], "tool_axis": {"angle": 0.1}}
    with TestClient(create_app(Settings(data_dir=tmp_path))) as client:
        r = client.post("/designs", json={**TINY_SPEC, "task_locations": [tsl]})
        assert r.status_code == 422, r.text
        assert [f["field"] for f in r.json()["fields"]] == ["task_locations.0.tool_axis"]
        tsl["tool_axis"]["direction"] = [0.0, 0.0, -1.0]
        r = client.post("/designs", json={**TINY_SPEC, "task_locations": [tsl]})
        assert r.status_code == 202, r.text
