"""Say no quickly (engine/precheck.py): each bound refuses at once, names the cause, and
never refuses a task that can be done (the witness tasks, whose arms do the job)."""
from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import pytest

from engine.pipeline import run_design
from engine.precheck import max_reach, refusal, signed_distance
from engine.spec import TaskSpec
from engine.task import prepare_task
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
