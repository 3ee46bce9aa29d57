"""Planning between TSLs: paths.json re-checked with independent FK + FCL."""
from __future__ import annotations

import json
import math
import time
from pathlib import Path

import fcl
import numpy as np
import pytest
import yourdfpy

from modsynth.engine.spec import TaskSpec
from tests.independent import signed_distance
from tests.planning_reference import base_pose, clearances, obstacle_objects
from modsynth.engine.motion.task_motion import make_validator, plan_task, resolve_joint_values
from modsynth.engine.motion.planning import PLANNERS, densify, plan
from modsynth.engine.motion.timing import velocity_limits
from modsynth.engine.task import prepare_task

ROOT = Path(__file__).resolve().parents[1]
TABLE2_DH = np.array([[0.0, 1.0367, 0.25], [0.3, 1.0624, 0.0], [0.3, 0.0, 0.0]])
TABLE2_Q = np.array([[2.6063, 2.1362, 1.7242], [2.336, 2.8469, 2.0784], [1.4483, 0.2030, 0.6573]])
LIMITS = np.tile([-np.pi, np.pi], (3, 1))


@pytest.fixture(scope="module")
def paper():
    return TaskSpec.model_validate(json.loads((ROOT / "examples/paper_case.json").read_text()))


@pytest.fixture(scope="module")
def table2(paper):
    """Table 2's arm; TSL 2's joint values re-solved by IK (the paper's are 3 cm off)."""
    Q, notes = resolve_joint_values(prepare_task(paper), TABLE2_DH, TABLE2_Q)
    assert notes[0] == notes[2] == "kept" and notes[1].startswith("re-solved by IK (position error 0.0307 m")
    return Q


def check_paths(spec: TaskSpec, dh, Q, vmax, doc: dict) -> None:
    """The acceptance checks, with the reference FK/FCL of tests/planning_reference.py."""
    base = base_pose(spec)
    obstacles = obstacle_objects(spec)
    segs = doc["segments"]
    assert [(s["from"], s["to"]) for s in segs] == [(k, k + 1) for k in range(len(Q) - 1)]
    for s in segs:
        assert "reason" not in s, s.get("reason")
        t = np.array([p["t"] for p in s["points"]])
        q = np.array([p["q"] for p in s["points"]])
        np.testing.assert_allclose(q[0], Q[s["from"]], atol=1e-12)
        turns = (q[-1] - Q[s["to"]]) / (2 * np.pi)  # continuous joints may end whole turns away
        np.testing.assert_allclose(turns, np.round(turns), atol=1e-12)
        wrapped = [s["joint_names"][j] for j in np.flatnonzero(np.round(turns))]
        assert wrapped == s.get("wrapped_joints", [])
        assert np.all(np.diff(t) > 0) and t[0] == 0.0
        assert np.all(np.abs(np.diff(q, axis=0)) / np.diff(t)[:, None] <= np.asarray(vmax) * (1 + 1e-9))
        assert np.max(np.abs(np.diff(q, axis=0))) <= math.radians(1.0) + 1e-12  # dense points
        for qi in q:
            obst, selfc = clearances(dh, qi, base, spec.link_width, obstacles)
            assert obst >= spec.safety_margin and selfc >= spec.safety_margin, (qi, obst, selfc)


def check_urdf_collisions(spec: TaskSpec, urdf_path: Path, doc: dict) -> None:
    """Every collision element of the exported URDF (yourdfpy FK) clears the obstacles by delta."""
    robot = yourdfpy.URDF.load(str(urdf_path))
    obstacles = obstacle_objects(spec)
    elements = [(name, c) for name, link in robot.link_map.items() for c in link.collisions]
    assert any(c.geometry.cylinder is not None for _, c in elements)  # the module cylinders are there
    for s in doc["segments"]:
        for p in s["points"]:
            robot.update_cfg(dict(zip(s["joint_names"], p["q"])))
            for name, c in elements:
                T = robot.get_transform(name, "world") @ (np.eye(4) if c.origin is None else c.origin)
                g = c.geometry
                geom = fcl.Box(*g.box.size) if g.box is not None else fcl.Cylinder(g.cylinder.radius, g.cylinder.length)
                obj = fcl.CollisionObject(geom, fcl.Transform(T[:3, :3], T[:3, 3]))
                d = min(signed_distance(obj, o) for o in obstacles)
                assert d >= spec.safety_margin - 1e-9, (name, p, d)


def test_paper_case_table2_arm_plans_every_segment(paper, table2):
    vmax = velocity_limits("HLL")  # the paper's H1-L4-L4
    planning, text = plan_task(prepare_task(paper), TABLE2_DH, table2, vmax, time_budget_s=3.0)
    assert planning["ok"], planning
    assert all(s["ok"] and s["duration_s"] > 0 for s in planning["segments"])
    doc = json.loads(text)
    assert all(s["joint_names"] == ["joint_1", "joint_2", "joint_3"] for s in doc["segments"])
    check_paths(paper, TABLE2_DH, table2, vmax, doc)


def test_cli_paper_case_writes_paths_json(paper, paper_cli):
    """The whole pipeline (synthesis -> planning) through the CLI, re-checked independently
    (the session's one real `modsynth design examples/paper_case.json`, tests/conftest.py)."""
    assert paper_cli.returncode == 0, paper_cli.stderr[-2000:]
    out = paper_cli.out  # read only
    result = json.loads((out / "result.json").read_text())
    planning = result["planning"]
    assert planning["ok"] and len(planning["segments"]) == len(paper.task_locations) - 1
    doc = json.loads((out / "paths.json").read_text())
    built = result["as_built"]  # the planned arm is the as-built one, timed with its units
    dh = np.array([[r["a"], r["alpha"], r["d"]] for r in built["dh"]])
    rpm = {"H": 12.2, "L": 20.3}
    vmax = [rpm[u] * 2 * math.pi / 60 for u in result["modules"]["selected"]]
    np.testing.assert_allclose(planning["velocity_limits"], vmax)
    assert built["feasible"]
    np.testing.assert_allclose(planning["joint_values"], built["joint_values"], atol=1e-12)  # kept as built
    check_paths(paper, dh, np.array(built["joint_values"]), vmax, doc)
    check_urdf_collisions(paper, out / "robot.urdf", doc)
    for s, summary in zip(doc["segments"], planning["segments"]):
        assert summary["duration_s"] == pytest.approx(s["points"][-1]["t"])


def test_goal_in_collision_gives_a_reason_within_budget(paper, table2):
    v = make_validator(prepare_task(paper), TABLE2_DH)
    goal = table2[1].copy()
    goal[0] += 0.3  # swings the forearm into a cube
    assert not v.is_valid(goal)
    t0 = time.perf_counter()
    res = plan(v, table2[0], goal, LIMITS, time_budget_s=1.0)
    assert time.perf_counter() - t0 < 1.0
    assert not res.ok and res.path.shape == (0, 3)
    assert res.reason.startswith("goal configuration in collision") and "obstacle" in res.reason


def test_start_equals_goal_is_one_point(paper, table2):
    v = make_validator(prepare_task(paper), TABLE2_DH)
    res = plan(v, table2[2], table2[2], LIMITS, time_budget_s=1.0)
    assert res.ok and res.path.shape == (1, 3) and res.length_rad == 0.0
    planning, text = plan_task(prepare_task(paper), TABLE2_DH, table2[[2, 2]], velocity_limits("HLL"))
    seg = json.loads(text)["segments"][0]
    assert planning["ok"] and [{k: p[k] for k in ("t", "q")} for p in seg["points"]] == [
        {"t": 0.0, "q": table2[2].tolist()}]


@pytest.mark.parametrize("name", ["RRTConnect", "RRTstar", "PRM", "BITstar", "KPIECE1"])
def test_planners_by_name(paper, table2, name):
    assert name in PLANNERS
    v = make_validator(prepare_task(paper), TABLE2_DH)
    res = plan(v, table2[0], table2[1], LIMITS, planner=name, time_budget_s=1.5)
    assert res.ok, res.reason
    assert res.planner == name
    np.testing.assert_array_equal(res.path[[0, -1]], table2[[0, 1]])
    assert v.check_many(densify(res.path)).all()


def test_detour_around_the_cubes(paper, table2):
    v = make_validator(prepare_task(paper), TABLE2_DH)
    assert not v.check_many(densify(table2[[1, 2]])).all()  # the straight line collides
    res = plan(v, table2[1], table2[2], LIMITS, time_budget_s=3.0)
    assert res.ok and len(res.path) > 2
    assert res.length_rad > np.linalg.norm(table2[2] - table2[1])


def test_unknown_planner_and_bad_limits(paper, table2):
    v = make_validator(prepare_task(paper), TABLE2_DH)
    with pytest.raises(ValueError, match="planner"):
        plan(v, table2[0], table2[1], LIMITS, planner="AStar")
    with pytest.raises(ValueError, match="limits"):
        plan(v, table2[0], table2[1], np.zeros(3))
    res = plan(v, table2[0], table2[1], np.tile([-1.0, 1.0], (3, 1)))
    assert not res.ok and "joint limits" in res.reason


def test_seeded_query_repeats(paper, table2):
    v = make_validator(prepare_task(paper), TABLE2_DH)
    a = plan(v, table2[1], table2[2], LIMITS, time_budget_s=3.0, seed=11)
    b = plan(v, table2[1], table2[2], LIMITS, time_budget_s=3.0, seed=11)
    assert a.ok and b.ok
    np.testing.assert_array_equal(a.path, b.path)


def test_motion_validator_checks_the_dense_states(paper, table2):
    """OMPL's motion check = every densified state valid (reference FK + FCL)."""
    from ompl import base as ob

    from modsynth.engine.motion.planning import DenseMotionValidator

    v = make_validator(prepare_task(paper), TABLE2_DH)
    si = ob.SpaceInformation(ob.RealVectorStateSpace(3))
    mv = DenseMotionValidator(si, v, 3, math.radians(1.0))
    space = si.getStateSpace()
    obstacles = obstacle_objects(paper)
    for (a, b), expected in (((table2[1], table2[2]), False), ((table2[0], table2[1]), True)):
        s1, s2 = space.allocState(), space.allocState()
        for j in range(3):
            s1[j], s2[j] = float(a[j]), float(b[j])
        ref = all(min(clearances(TABLE2_DH, q, np.eye(4), paper.link_width, obstacles)) >= paper.safety_margin
                  for q in densify(np.stack([a, b])))
        assert ref is expected
        assert mv.checkMotion(s1, s2) is ref


def _one_link_blocked_at_zero():
    """One 0.3 m link turning about z; a cube at theta = 0 blocks the way inside [-pi, pi]."""
    spec = TaskSpec.model_validate({"task_locations": [{"position": [0.3, 0, 0]}], "safety_margin": 0.005,
                                    "obstacles": [{"type": "box", "size": [0.1, 0.1, 0.1], "position": [0.25, 0, 0]}]})
    return spec, np.array([[0.3, 0.0, 0.0]])


def test_continuous_joint_turns_past_the_limit_only_when_needed():
    spec, dh = _one_link_blocked_at_zero()
    v = make_validator(prepare_task(spec), dh)
    lim = np.array([[-np.pi, np.pi]])
    qs, qg = np.array([-2.5]), np.array([2.5])
    res = plan(v, qs, qg, lim, time_budget_s=1.0)
    assert not res.ok and "no path" in res.reason
    res = plan(v, qs, qg, lim, time_budget_s=1.0, continuous=np.array([True]))
    assert res.ok and res.wrapped == [0]
    assert res.path[-1, 0] == pytest.approx(2.5 - 2 * np.pi, abs=1e-12)
    assert np.all(np.abs(densify(res.path)[:, 0]) > 0.5)  # it went round the back
    res = plan(v, np.array([-2.5]), np.array([-1.0]), lim, time_budget_s=1.0, continuous=np.array([True]))
    assert res.ok and res.wrapped == []  # a path within the limits is preferred
    planning, text = plan_task(prepare_task(spec), dh, np.array([[-2.5], [2.5]]), np.array([1.0]), time_budget_s=1.0)
    assert planning["ok"] and planning["segments"][0]["wrapped_joints"] == ["joint_1"]
    check_paths(spec, dh, np.array([[-2.5], [2.5]]), [1.0], json.loads(text))


def test_a_clear_straight_line_is_the_path_without_a_planner():
    """Where the straight joint-space line is clear, it is the path: two waypoints, and the
    states checked are just the line's dense states (start and goal included); where it is
    blocked within the limits but clear a whole turn round, that turn is taken."""
    spec, dh = _one_link_blocked_at_zero()
    v = make_validator(prepare_task(spec), dh)
    lim = np.array([[-np.pi, np.pi]])
    res = plan(v, np.array([-2.5]), np.array([-1.0]), lim, time_budget_s=1.0)
    assert res.ok and res.path.shape == (2, 1) and res.wrapped == []
    assert res.states_checked == len(densify(res.path))
    res = plan(v, np.array([-2.5]), np.array([2.5]), lim, time_budget_s=1.0, continuous=np.array([True]))
    assert res.ok and res.path.shape == (2, 1) and res.wrapped == [0]
    assert res.path[-1, 0] == pytest.approx(2.5 - 2 * np.pi, abs=1e-12)


class _Slower:
    """A validator that answers as ``inner`` but spends ``extra`` [s] more on every state:
    the same query on a machine (or under a load) that checks states more slowly."""

    def __init__(self, inner, extra: float):
        self.inner, self.extra, self.margin = inner, extra, inner.margin
        self.waited = 0.0  # [s] spent on top of the inner checks

    @property
    def checks(self) -> int:
        return self.inner.checks

    def _wait(self, k: int = 1) -> None:
        t0 = time.perf_counter()
        while time.perf_counter() < t0 + k * self.extra:
            pass
        self.waited += time.perf_counter() - t0

    def is_valid(self, q) -> bool:
        self._wait()
        return self.inner.is_valid(q)

    def first_invalid(self, Q) -> int:
        before = self.inner.checks
        bad = self.inner.first_invalid(Q)
        self._wait(self.inner.checks - before)  # the states it did check
        return bad

    def clearance(self, q):
        return self.inner.clearance(q)


def _two_links_blocked_when_straight():
    """Two 0.3 m links turning about z; a cube where the stretched arm points along x: the
    straight line from q = (-1, 0) to (1, 0) passes through it, a bent elbow goes round."""
    spec = TaskSpec.model_validate({"task_locations": [{"position": [0.6, 0, 0]}], "safety_margin": 0.005,
                                    "obstacles": [{"type": "box", "size": [0.1, 0.1, 0.1], "position": [0.62, 0, 0]}]})
    return spec, np.array([[0.3, 0.0, 0.0], [0.3, 0.0, 0.0]])


def test_a_planning_budget_is_work_so_a_slower_machine_plans_the_same_path():
    """The budget buys state checks, not seconds: with every state check made ~1.5x slower,
    a query that needs the planner (its straight line is blocked) ends with the same path,
    the same checks and the same status; a query with no path ends with the same number of
    checks."""
    spec, dh = _two_links_blocked_when_straight()
    v = make_validator(prepare_task(spec), dh)
    lim = np.array([[-np.pi, np.pi]] * 2)
    qs, qg = np.array([-1.0, 0.0]), np.array([1.0, 0.0])
    assert not v.is_valid(np.zeros(2))  # the straight line is blocked
    t0 = time.perf_counter()
    fast = plan(v, qs, qg, lim, time_budget_s=0.5, seed=3)
    t_fast = time.perf_counter() - t0
    per_state = t_fast / max(fast.states_checked, 1)
    slower = _Slower(v, 0.5 * per_state)  # (the wall-clock backstop, 4x the budget, is far)
    slow = plan(slower, qs, qg, lim, time_budget_s=0.5, seed=3)
    assert fast.ok and slow.ok and len(fast.path) > 2  # a planned path, not the line
    assert slower.waited > 0.3 * t_fast  # it was slower ...
    np.testing.assert_array_equal(fast.path, slow.path)  # ... and did the same work
    assert (fast.states_checked, fast.status) == (slow.states_checked, slow.status)
    spec, dh = _one_link_blocked_at_zero()
    v = make_validator(prepare_task(spec), dh)
    qs, qg, lim = np.array([-2.5]), np.array([2.5]), np.array([[-np.pi, np.pi]])
    none = [plan(w, qs, qg, lim, time_budget_s=0.2, seed=3) for w in (v, _Slower(v, 0.5 * per_state))]
    assert not none[0].ok and not none[1].ok and "state checks" in none[0].reason
    assert none[0].states_checked == none[1].states_checked


def test_the_search_mode_stops_at_the_first_tsl_in_collision():
    """stop_on_failure (the design search): once a TSL has no collision-free IK solution the
    later TSLs are not re-solved, and no segment goes to the planner (each says why)."""
    spec, dh = _one_link_blocked_at_zero()
    spec = spec.model_copy(update={"task_locations": [spec.task_locations[0]] * 3})
    task = prepare_task(spec)
    Q0 = np.zeros((3, 1))  # the link lies in the cube at every TSL
    Q, notes = resolve_joint_values(task, dh, Q0, time_budget_s=0.2, stop_on_failure=True)
    assert notes[0].startswith("kept although") and notes[1:] == ["not checked: an earlier TSL has no "
                                                                  "collision-free IK solution"] * 2
    planning, text = plan_task(task, dh, Q, np.array([1.0]), time_budget_s=1.0, stop_on_failure=True)
    segs = json.loads(text)["segments"]
    assert not planning["ok"] and all(s["reason"].startswith("not planned: TSL 0 is not a valid state (link")
                                      for s in segs), segs
    assert all("states_checked" not in s for s in segs)  # nothing was planned
    _, notes = resolve_joint_values(task, dh, Q0, time_budget_s=0.2)  # the default re-solves every TSL
    assert all(note.startswith("kept although") for note in notes)


def test_spec_planning_options_reach_the_stage(paper, table2):
    """spec.planning picks the planner and the acceleration limit: a 10x lower limit
    makes the same (seeded) motion slower, and every accel between points stays within it."""
    from modsynth.engine.motion.task_motion import run_stage

    durations = {}
    for acc in (2.0, 0.2):
        spec = paper.model_copy(update={"planning": paper.planning.model_copy(
            update={"planner": "RRTConnect", "acceleration_limit": acc, "time_budget_s": 3.0})})
        planning, text = run_stage(prepare_task(spec), TABLE2_DH, table2, units="HLL")
        assert planning["ok"] and planning["planner"] == "RRTConnect"
        durations[acc] = sum(s["duration_s"] for s in planning["segments"])
        for seg in json.loads(text)["segments"]:
            t = np.array([p["t"] for p in seg["points"]])
            q = np.array([p["q"] for p in seg["points"]])
            dt = np.diff(t)
            v = np.diff(q, axis=0) / dt[:, None]  # mean velocity per interval, at its midpoint
            a = np.diff(v, axis=0) / (0.5 * (dt[1:] + dt[:-1]))[:, None]  # between the midpoints
            assert np.all(np.abs(a) <= acc * (1 + 1e-6) + 1e-9), np.abs(a).max() / acc
    assert durations[0.2] > 1.5 * durations[2.0]
