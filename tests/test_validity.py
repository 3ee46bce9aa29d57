"""FCL state validity against an independent FK + FCL distance reference."""
from __future__ import annotations

import json
from pathlib import Path

import fcl
import numpy as np
import pytest

from modsynth.engine.spec import TaskSpec
from tests.independent import signed_distance
from tests.planning_reference import base_pose, clearances, dh_frames, obstacle_objects
from modsynth.engine.synthesis.collision import build_scene
from modsynth.engine.motion.task_motion import make_validator
from modsynth.engine.motion.validity import Attachment, StateValidator
from modsynth.engine.task import prepare_task

ROOT = Path(__file__).resolve().parents[1]
TABLE2_DH = np.array([[0.0, 1.0367, 0.25], [0.3, 1.0624, 0.0], [0.3, 0.0, 0.0]])


@pytest.fixture(scope="module")
def paper():
    return TaskSpec.model_validate(json.loads((ROOT / "examples/paper_case.json").read_text()))


def _spec(obstacles, margin=0.005, width=0.04):
    return TaskSpec.model_validate({"task_locations": [{"position": [0.3, 0, 0]}], "obstacles": obstacles,
                                    "safety_margin": margin, "link_width": width})


def test_matches_independent_reference_on_random_states(paper):
    v = StateValidator(TABLE2_DH, np.eye(4), paper.link_width, build_scene(paper), paper.safety_margin)
    Q = np.random.default_rng(3).uniform(-np.pi, np.pi, (250, 3))
    got = v.check_many(Q)
    obstacles = obstacle_objects(paper)
    ref = np.array([min(clearances(TABLE2_DH, q, np.eye(4), paper.link_width, obstacles)) >= paper.safety_margin
                    for q in Q])
    assert 0.2 < ref.mean() < 0.95  # both outcomes are exercised
    np.testing.assert_array_equal(got, ref)
    np.testing.assert_array_equal([v.is_valid(q) for q in Q[:60]], ref[:60])
    assert v.checks == 250 + 60


@pytest.mark.parametrize("gap, valid", [(0.0051, True), (0.0049, False), (0.0, False), (-0.01, False), (0.02, True)])
def test_margin_is_exact_at_delta(gap, valid):
    # one link along x from the origin, section 0.04: its face is at y = 0.02
    spec = _spec([{"type": "box", "size": [0.1, 0.1, 0.1], "position": [0.15, 0.02 + gap + 0.05, 0.0]}])
    v = StateValidator(np.array([[0.3, 0.0, 0.0]]), np.eye(4), spec.link_width, build_scene(spec), 0.005)
    assert v.is_valid(np.zeros(1)) is valid
    assert bool(v.check_many(np.zeros((1, 1)))[0]) is valid


def test_corner_of_inflated_box_is_not_a_false_alarm():
    # obstacle diagonal to the link's end: the margin-inflated box touches it, the true
    # distance (about 7 mm) exceeds the margin, so the exact fallback must accept it
    e = 0.005
    spec = _spec([{"type": "box", "size": [0.1, 0.1, 0.1], "position": [0.3 + e + 0.05, 0.02 + e + 0.05, 0.0]}])
    v = StateValidator(np.array([[0.3, 0.0, 0.0]]), np.eye(4), spec.link_width, build_scene(spec), 0.006)
    obst, _ = clearances(np.array([[0.3, 0.0, 0.0]]), np.zeros(1), np.eye(4), 0.04, obstacle_objects(spec))
    assert obst > 0.006
    assert v.is_valid(np.zeros(1))


def test_self_collision_and_reason():
    # two long links folding back onto the first one
    dh = np.array([[0.3, 0.0, 0.0], [0.3, 0.0, 0.0], [0.3, 0.0, 0.0]])
    spec = _spec([])
    v = StateValidator(dh, np.eye(4), spec.link_width, build_scene(spec), 0.005)
    assert v.is_valid(np.array([0.0, 0.5, 0.5]))
    folded = np.array([0.0, 2.9, 2.9])
    _, selfc = clearances(dh, folded, np.eye(4), 0.04, [])
    assert selfc < 0.005
    assert not v.is_valid(folded)
    assert "self clearance" in v.clearance(folded).describe(0.005)


def test_reason_names_the_obstacle():
    spec = _spec([{"type": "box", "name": "fixture", "size": [0.1, 0.1, 0.1], "position": [0.15, 0.0, 0.0]}])
    v = StateValidator(np.array([[0.3, 0.0, 0.0]]), np.eye(4), 0.04, build_scene(spec), 0.005, ["fixture"])
    assert not v.is_valid(np.zeros(1))
    assert "fixture" in v.clearance(np.zeros(1)).describe(0.005)


def test_bad_shapes_raise():
    spec = _spec([])
    with pytest.raises(ValueError, match="dh"):
        StateValidator(np.zeros((3, 2)), np.eye(4), 0.04, build_scene(spec), 0.005)
    v = StateValidator(np.array([[0.3, 0.0, 0.0]]), np.eye(4), 0.04, build_scene(spec), 0.005)
    with pytest.raises(ValueError, match="Q"):
        v.check_many(np.zeros((2, 3)))


def test_rotated_base_and_longer_arm_match_reference(paper):
    """Per-state fast path (pose_one) and batch path against the reference, 5 DoF, moved base."""
    raw = json.loads((ROOT / "examples/paper_case.json").read_text())
    raw["base_pose"] = {"position": [0.05, -0.1, 0.02], "rpy": [0.2, -0.1, 0.4]}
    spec = TaskSpec.model_validate(raw)
    dh = np.array([[0.05, 0.9, 0.2], [0.2, -1.2, 0.05], [0.0, 1.4, 0.15], [0.15, 0.3, 0.0], [0.1, 0.0, 0.05]])
    v = make_validator(prepare_task(spec), dh)
    Q = np.random.default_rng(5).uniform(-np.pi, np.pi, (150, 5))
    base = base_pose(spec)
    obstacles = obstacle_objects(spec)
    ref = []
    for q in Q:
        obst, selfc = clearances(dh, q, base, spec.link_width, obstacles)
        ref.append(min(obst, selfc) >= spec.safety_margin)
    ref = np.array(ref)
    assert 0.1 < ref.mean() < 0.95
    np.testing.assert_array_equal([v.is_valid(q) for q in Q], ref)
    np.testing.assert_array_equal(v.check_many(Q), ref)


def test_attachments_follow_their_bodies_and_count_against_obstacles():
    """A cylinder on link 2 and one on the tool, checked against own FK + own FCL."""
    spec = _spec([{"type": "box", "size": [0.1, 0.1, 0.1], "position": [0.3, 0.25, 0.1]}])
    dh = np.array([[0.0, np.pi / 2, 0.2], [0.25, 0.0, 0.0], [0.2, 0.0, 0.0]])
    pose = np.eye(4)
    pose[:3, 3] = [0.05, 0.0, 0.0]
    atts = [Attachment("actuator", 2, ("cylinder", (0.04, 0.08)), pose),
            Attachment("flange", 4, ("box", (0.06, 0.06, 0.02)), np.eye(4))]
    v = StateValidator(dh, np.eye(4), 0.04, build_scene(spec), 0.005, attachments=atts)
    plain = StateValidator(dh, np.eye(4), 0.04, build_scene(spec), 0.005)
    Q = np.random.default_rng(9).uniform(-np.pi, np.pi, (200, 3))
    rot, cen = v.poses(Q)
    obstacles = obstacle_objects(spec)
    ref = []
    for j, q in enumerate(Q):
        r1, c1 = v.pose_one(q)
        np.testing.assert_allclose(np.array(r1[6:]), rot[j, 6:], atol=1e-12)
        np.testing.assert_allclose(np.array(c1[6:]), cen[j, 6:], atol=1e-12)
        F = dh_frames(dh, q, np.eye(4))
        Rz = np.eye(4)
        Rz[:2, :2] = [[np.cos(q[1]), -np.sin(q[1])], [np.sin(q[1]), np.cos(q[1])]]
        bodies = [F[1] @ Rz @ pose, F[3]]  # link_2 = frame 1 turned by theta_2; the tool frame
        objs = [fcl.CollisionObject(fcl.Cylinder(0.04, 0.08), fcl.Transform(bodies[0][:3, :3], bodies[0][:3, 3])),
                fcl.CollisionObject(fcl.Box(0.06, 0.06, 0.02), fcl.Transform(bodies[1][:3, :3], bodies[1][:3, 3]))]
        att_clear = min(signed_distance(o, ob) for o in objs for ob in obstacles)
        ref.append(min(min(clearances(dh, q, np.eye(4), 0.04, obstacles)), att_clear) >= 0.005)
    ref = np.array(ref)
    assert (v.check_many(Q) == ref).all() and ([v.is_valid(q) for q in Q] == ref).all()
    assert (plain.check_many(Q) & ~ref).any()  # the attachments make a difference here
    bad = Q[np.flatnonzero(plain.check_many(Q) & ~ref)[0]]
    assert v.clearance(bad).part in ("actuator", "flange")
    with pytest.raises(ValueError, match="body"):
        StateValidator(dh, np.eye(4), 0.04, build_scene(spec), 0.005, attachments=[Attachment("x", 5, atts[0].shape, pose)])
