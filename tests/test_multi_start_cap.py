"""How many multi-start designs a DoF checks (engine.design_search.multi_start_cap): fewer
where the continuous designs that meet the task are isolated points, by count of the DH
entries and joint values against the pose components the TSLs fix (Task.spare_unknowns);
and how many starts the binary search's probe of a DoF runs (engine.synthesis.search.probe_starts):
fewer where the TSLs fix a whole pose's worth of components more than the arm has unknowns."""
from __future__ import annotations

import json

import numpy as np

from modsynth.engine.design_search import MAX_DESIGNS, MAX_ISOLATED, multi_start_cap
from modsynth.engine.synthesis.search import PROBE_OVERDETERMINED_STARTS, probe_starts, synthesize
from modsynth.engine.spec import TaskSpec
from modsynth.engine.task import prepare_task
from tests.modules_helpers import ROOT


def _task(name: str, **tsl_changes):
    raw = json.loads((ROOT / "examples" / name).read_text())
    for t in raw["task_locations"]:
        t.update(tsl_changes)
    return prepare_task(TaskSpec.model_validate(raw))


def test_full_poses_count_six_components_and_positions_three():
    ptp2 = _task("cobra_PTP_2.json")  # 3 full poses: 18 fixed components
    np.testing.assert_array_equal(ptp2.targets.tol.fixed_components, [6, 6, 6])
    # n = 3: 9 DH entries + 9 joint values = 18, isolated; n = 4: 12 + 12 > 18
    assert multi_start_cap(ptp2, 3) == MAX_ISOLATED and multi_start_cap(ptp2, 4) == MAX_DESIGNS
    paper = _task("paper_case.json")  # 3 positions: 9; n = 2: 6 + 6 > 9
    np.testing.assert_array_equal(paper.targets.tol.fixed_components, [3, 3, 3])
    assert multi_start_cap(paper, 2) == MAX_DESIGNS


def test_a_free_axis_and_a_tool_axis_fix_fewer_components():
    boxed = _task("cobra_PTP_2.json", position_tolerance=None,
                  position_intervals={"x": [-0.01, 0.01], "y": [-0.01, 0.01]})  # z free
    np.testing.assert_array_equal(boxed.targets.tol.fixed_components, [5, 5, 5])
    assert multi_start_cap(boxed, 3) == MAX_DESIGNS  # 18 > 15
    axis = _task("cobra_PTP_2.json", orientation_tolerance=None, tool_axis={"angle": 0.1})
    np.testing.assert_array_equal(axis.targets.tol.fixed_components, [5, 5, 5])


def test_a_path_task_keeps_the_full_count():
    """A path's samples are not independent poses (CoBRA's traj_1, a line at a fixed
    orientation, is traced by a planar 3-joint arm): the count is not applied there."""
    poses = [{"position": [0.45, -0.05 + 0.1 * i / 99, 0.3], "orientation_rpy": [0.0, 1.57, 0.0]} for i in range(100)]
    task = prepare_task(TaskSpec.model_validate({"paths": [{"poses": poses}], "dof_candidates": [2, 3, 4]}))
    rows = len(task.targets.tol.o_kind)  # the path's rows (a subsample of its poses)
    assert 3 * 2 + 2 * rows <= int(task.targets.tol.fixed_components.sum())  # isolated by the count at n = 2
    assert multi_start_cap(task, 2) == MAX_DESIGNS


def test_the_probe_of_an_overdetermined_dof_runs_fewer_starts():
    ptp2 = _task("cobra_PTP_2.json")  # 3 full poses, 18 components
    # n = 2: 6 DH entries + 6 joint values = 12, six short of 18: capped; n = 3: 18, isolated: not
    assert [ptp2.spare_unknowns(n) for n in (2, 3, 4)] == [-6, 0, 6]
    assert probe_starts(ptp2, 2) == PROBE_OVERDETERMINED_STARTS < ptp2.spec.max_starts
    assert probe_starts(ptp2, 3) == probe_starts(ptp2, 4) == ptp2.spec.max_starts
    assert probe_starts(ptp2.with_starts(8), 2) == 8  # never more than the spec's own count
    # a base region's free coordinates are unknowns too: x and yaw free lift n = 2 to -4
    raw = json.loads((ROOT / "examples" / "cobra_PTP_2.json").read_text())
    p = raw.get("base_pose", {}).get("position", [0.0, 0.0, 0.0])
    raw["base_region"] = {"x": [p[0] - 0.1, p[0] + 0.1], "yaw": [-0.5, 0.5]}
    region = prepare_task(TaskSpec.model_validate(raw))
    assert region.spare_unknowns(2) == -4 and probe_starts(region, 2) == region.spec.max_starts


def test_a_path_task_is_never_capped():
    poses = [{"position": [0.45, -0.05 + 0.1 * i / 99, 0.3], "orientation_rpy": [0.0, 1.57, 0.0]} for i in range(100)]
    task = prepare_task(TaskSpec.model_validate({"paths": [{"poses": poses}], "dof_candidates": [2, 3, 4]}))
    assert task.spare_unknowns(2) is None and probe_starts(task, 2) == task.spec.max_starts


def test_the_capped_probe_says_so_in_the_search_trace():
    """PTP_3's binary search probes 5, 3 and 2 joints; at 2 (six components short) it runs the
    capped starts, finds nothing, and its trace and reason say how many and why."""
    task = _task("cobra_PTP_3.json")
    res = synthesize(task)
    assert res.dof == 3
    at2 = next(s for s in res.search if s["dof"] == 2)
    assert not at2["feasible"] and at2["starts"] == PROBE_OVERDETERMINED_STARTS
    assert f"no feasible design in {PROBE_OVERDETERMINED_STARTS} starts" in at2["reason"]
    assert "6 pose components more than a 2-joint arm has unknowns" in at2["reason"]
    assert all(s["starts"] <= task.spec.max_starts for s in res.search)
