"""Say no quickly (engine/precheck.py): each bound refuses at once, names the cause, and
never refuses a task that can be done (the witness tasks, whose arms do the job)."""
from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import pytest

from modsynth.engine.pipeline import run_design
from modsynth.engine.precheck import max_reach, refusal, signed_distance
from modsynth.engine.spec import TaskSpec
from modsynth.engine.task import prepare_task
from tests.known_arm import chain
from tests.witness import FAMILIES, witness_task

ROOT = Path(__file__).resolve().parent.parent
PAPER = json.loads((ROOT / "examples" / "paper_case.json").read_text())


def _paper(**change) -> TaskSpec:
    spec = json.loads(json.dumps(PAPER))
    for k, v in change.items():
        spec[k] = v(spec[k]) if callable(v) else v
    return TaskSpec.model_validate(spec)


def _refused_fast(spec: TaskSpec) -> dict:
    t0 = time.monotonic()
    r = run_design(spec).result
    assert time.monotonic() - t0 < 3.0
    assert r["status"] == "infeasible" and r["reason"].startswith("refused before any search")
    return r


def test_a_tsl_inside_a_box_is_refused_naming_the_tsl_and_the_box():
    spec = _paper(task_locations=lambda t: [{"position": [0.3, 0.1, 0.5]}] + t[1:])  # obstacle 0's centre
    r = _refused_fast(spec)
    assert "TSL 0" in r["reason"] and "inside obstacle 0" in r["reason"] and "0.0500 m deep" in r["reason"]
    assert not r["checks"]["clearance"]["ok"] and r["refused"] == "clearance"


def test_a_tsl_within_delta_of_a_box_is_refused_and_one_just_outside_is_not():
    # obstacle 0 is the cube at (0.3, 0.1, 0.5) of side 0.1: its top face is z = 0.55
    tol = PAPER["position_tolerance"]
    inside = _paper(task_locations=lambda t: [{"position": [0.3, 0.1, 0.55 + 0.004 - tol]}] + t[1:])
    r = _refused_fast(inside)
    assert "nearer than delta" in r["reason"] and "obstacle 0" in r["reason"]
    outside = _paper(task_locations=lambda t: [{"position": [0.3, 0.1, 0.55 + 0.006 + tol]}] + t[1:])
    assert refusal(prepare_task(outside)) is None


def test_a_tsl_beyond_every_arm_within_the_bounds_is_refused_with_the_figures():
    spec = _paper(task_locations=lambda t: t[:2] + [{"position": [7.0, 0.0, 0.5]}])
    r = _refused_fast(spec)
    reach = 8 * np.hypot(0.5, 0.5)
    assert "TSL 2" in r["reason"] and f"at most {reach:.3f} m" in r["reason"] and "7.018 m" in r["reason"]
    assert r["refused"] == "reach"


def test_the_reach_bound_is_tight_for_a_stretched_chain():
    # a chain with every a and d at its bound, the twists 0 and the joints 0 spans n*(a, 0, d)
    # in the plane: sqrt((n a)^2 + (n d)^2) = n sqrt(a^2 + d^2), the bound itself
    spec = _paper()
    n, a, d = 4, 0.5, 0.5
    tip = chain(np.array([[a, 0.0, d]] * n), np.zeros(n))[-1][:3, 3]
    assert np.linalg.norm(tip) == pytest.approx(max_reach(prepare_task(spec), n))


def test_the_base_inside_an_obstacle_is_refused_and_a_base_on_a_surface_is_not():
    inside = _paper(obstacles=lambda o: o + [{"type": "cylinder", "radius": 0.2, "length": 0.1,
                                              "position": [0.0, 0.0, 0.0]}])
    r = _refused_fast(inside)
    assert "the base" in r["reason"] and "obstacle 10" in r["reason"]
    table = _paper(obstacles=lambda o: o + [{"type": "box", "size": [0.6, 0.6, 0.1], "position": [0.0, 0.0, -0.05]}])
    assert refusal(prepare_task(table)) is None


@pytest.mark.parametrize("shape,pose_xyz,point,expected", [
    (("box", (0.2, 0.4, 0.6)), (1.0, 0.0, 0.0), (1.0, 0.0, 0.0), -0.1),
    (("box", (0.2, 0.4, 0.6)), (1.0, 0.0, 0.0), (1.4, 0.5, 0.0), np.hypot(0.3, 0.3)),
    (("sphere", (0.3,)), (0.0, 0.0, 1.0), (0.0, 0.5, 1.0), 0.2),
    (("cylinder", (0.1, 1.0)), (0.0, 0.0, 0.0), (0.0, 0.0, 0.2), -0.1),
    (("cylinder", (0.1, 1.0)), (0.0, 0.0, 0.0), (0.4, 0.0, 0.9), np.hypot(0.3, 0.4)),
])
def test_signed_distances_by_brute_force_geometry(shape, pose_xyz, point, expected):
    pose = np.eye(4)
    pose[:3, 3] = pose_xyz
    assert signed_distance(np.array(point), shape, pose) == pytest.approx(expected)


@pytest.mark.parametrize("family", ["2dof_4positions", "3dof_3poses_cluttered"])
def test_no_bound_refuses_a_witness_task(family):
    # every family and seed of the bench is checked by bench/whole_job.py (its refusal count)
    n, N, position_only, boxes = FAMILIES[family]
    spec, _, _ = witness_task(n, N, 0, position_only, boxes)
    assert refusal(prepare_task(spec)) is None


def _tilted_paper(tsl2: list[float]) -> TaskSpec:
    """The paper case with the base turned 90 deg about x (joint 1's axis horizontal, along
    -y) and TSL 2 moved (bench/whole_job_tasks.py's too_heavy task is this at 5 m)."""
    return _paper(base_pose={"position": [0.0, 0.0, 0.0], "rpy": [np.pi / 2, 0.0, 0.0]},
                  task_locations=lambda t: t[:2] + [{"position": tsl2}])


def test_a_tsl_whose_arm_joint_1_cannot_hold_is_refused_naming_the_torques():
    r = _refused_fast(_tilted_paper([5.0, 0.0, 0.0]))
    assert r["refused"] == "torque" and "TSL 2" in r["reason"] and "joint 1" in r["reason"]
    assert "nominal 12.0 N m" in r["reason"]


def test_the_torque_bound_is_below_the_torque_of_the_arm_it_is_tight_for():
    # with d held at 0, the bound's levers are those of the arm stretched along the base's x
    # axis (a = 0.5 m, twists 0, joints 0): joint k's module at 0.5 (k - 1) m, the tool at
    # 4 m; pinocchio's gravity torque of that arm (its links and casings too) is at least the bound
    from modsynth.engine.modules.mapping import map_dh
    from modsynth.engine.modules.mass_model import build_bodies
    from modsynth.engine.motion.dynamics import ArmDynamics
    from modsynth.engine.precheck import torque_refusal
    base = _tilted_paper([0.3, 0.0, 0.5])
    task = prepare_task(base)
    m = map_dh(np.array([[0.5, 0.0, 0.0]] * 8), task.catalog, base.bounds)
    bodies = build_bodies(m, "L" * 8, task.catalog, base.link_width, base.payload_kg)
    g1 = ArmDynamics(m.dh, task.base, bodies, task.catalog.gravity_m_s2.value, np.ones(8)).gravity_ratio(np.zeros(8))[0]
    tip = (task.base @ chain(m.dh, np.zeros(8))[-1])[:3, 3]
    far = _tilted_paper(tip.tolist()).model_copy(update={"dof_candidates": [8]})
    far.bounds.d = [0.0, 0.0]
    why = torque_refusal(prepare_task(far))
    bound = float(why.split("at least ")[1].split(" N m")[0])
    assert 0.5 * g1 < bound <= g1, (bound, g1)


def test_a_tilted_base_near_its_tsls_is_not_refused():
    assert refusal(prepare_task(_tilted_paper([0.1, 0.5, 0.5]))) is None
