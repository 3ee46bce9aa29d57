"""A DoF is feasible when an arm *as built* does the whole job: reach, clearance with
its real parts, torque and motion; every "succeeded" design is re-checked from its files
apart from the engine (tests/job_reference.py)."""
import json

import pytest

from modsynth.engine.spec import TaskSpec
from tests.job_reference import recheck_job
from tests.witness import FAMILIES, witness_task
from modsynth.engine.design_search import CHECKS
from modsynth.engine.pipeline import _below, run_design

PAPER = json.load(open("examples/paper_case.json"))


def _all_ok(result: dict) -> bool:
    return set(result["checks"]) == set(CHECKS) and all(c["ok"] for c in result["checks"].values())


def test_paper_case_does_the_whole_job(paper_cli, tmp_path):
    # the session's one real `modsynth design examples/paper_case.json` (tests/conftest.py)
    r = json.loads((paper_cli.out / "result.json").read_text())
    assert r["status"] == "succeeded", r["reason"]
    assert r["dof"] <= 3 and _all_ok(r), r["checks"]
    assert r["buildable_search"][-1] == {**r["buildable_search"][-1], "dof": r["dof"], "feasible": True}
    files = {name: (paper_cli.out / name).read_text() for name in ("robot.urdf", "robot.srdf", "paths.json")}
    recheck_job(PAPER, r, files, tmp_path)


def test_a_succeeded_reason_claims_only_the_smaller_dofs_decided():
    """When the time limit cut the continuous binary search, "no continuous design below n"
    would claim the DoFs it never tried."""
    assert _below([2, 3, 4, 5], {"dof": 4, "untried_dof": []}) == "no continuous design exists below 4"
    assert _below([2, 3, 4, 5], {"dof": 4, "untried_dof": [2, 5]}) == "no continuous design exists at [3]"
    assert _below([2, 3, 4], {"dof": 4, "untried_dof": [2, 3]}) == "no smaller DoF was decided"


def test_designs_rejected_before_planning_do_not_use_up_the_planned_count():
    """Per DoF at most MAX_DESIGNS designs are planned, MAX_DESIGNS of the multi-start
    checked and MAX_CHECKED checked in all: a design of the cheap sources rejected at its
    TSLs (no segment planned) counts toward the last only."""
    from modsynth.engine.design_search import MAX_CHECKED, MAX_DESIGNS, Candidate, DofOutcome

    def cand(reason, source="twist tuples"):
        return Candidate(4, {"planning": {"segments": [{"reason": reason}]}}, source=source)

    cheap = DofOutcome(4, [cand("not planned: TSL 0 is not a valid state (clear)")] * (MAX_CHECKED - 1))
    assert not any(c.planned for c in cheap.candidates) and not cheap.spent
    cheap.candidates.append(cand("not planned: TSL 2 is not a valid state (clear)"))
    assert cheap.spent
    planned = DofOutcome(4, [cand("RRTConnect found no path")] * (MAX_DESIGNS - 1) + [cand(None)])
    assert all(c.planned for c in planned.candidates) and planned.spent
    assert not DofOutcome(4, [cand("RRTConnect found no path")] * (MAX_DESIGNS - 1)).spent
    # each design of the multi-start costs its SLSQP phases: at most MAX_DESIGNS of them
    multi = [cand("not planned: TSL 0 is not a valid state (clear)", "multi-start")] * MAX_DESIGNS
    assert DofOutcome(4, multi).spent and not DofOutcome(4, multi[1:]).spent


@pytest.mark.parametrize("family,seed", [("2dof_4positions", 0), ("3dof_3poses", 1), ("4dof_5poses", 1),
                                         ("4dof_5poses", 9)])
def test_witness_task_gets_at_most_its_dof_and_does_the_job(family, seed, tmp_path):
    # 4dof_5poses seed 9: its last segment is timed by the last resort (rest at every
    # waypoint), whose TOPP-RA samples once fell between the validated 1-deg states, the
    # tool flange 0.15 mm inside the margin (the re-check below caught it)
    n, N, position_only, boxes = FAMILIES[family]
    spec, dh, q = witness_task(n, N, seed, position_only, boxes)
    out = run_design(spec)
    r = out.result
    assert r["status"] == "succeeded", r["reason"]
    assert r["dof"] <= n and _all_ok(r)
    recheck_job(spec.model_dump(mode="json"), r, out.artifacts, tmp_path)


def test_tiny_time_limit_says_what_was_not_tried():
    r = run_design(TaskSpec.model_validate({**PAPER, "time_limit_s": 0.05})).result
    assert r["status"] == "infeasible"
    assert r["untried_dof"] and "not tried within the time limit of 0.05 s" in r["reason"], r["reason"]
    assert str(r["untried_dof"]) in r["reason"]
    assert not any(c["ok"] for c in r["checks"].values())
    assert all(c["reason"].startswith("not proven") or "not tried" in c["reason"] or "time limit" in c["reason"]
               for c in r["checks"].values()), r["checks"]


def test_module_geometry_not_link_boxes_collides():
    """A table top 3.5 cm under the base frame: no link box comes near it, but every
    base actuator housing (4.5 cm / 3.75 cm below the frame) sinks into it.  Each
    design is rejected on clearance naming the module, and the search goes on."""
    table = {"type": "box", "name": "table", "size": [1.0, 1.0, 0.05], "position": [0.0, 0.0, -0.06]}
    spec = TaskSpec.model_validate({**PAPER, "obstacles": PAPER["obstacles"] + [table],
                                    "dof_candidates": [3], "max_starts": 16, "time_limit_s": 240})
    r = run_design(spec).result
    assert r["status"] == "infeasible"
    designs = r["buildable_search"][0]["designs"]
    module = [d["failed"] for d in designs if d["failed"].startswith("clearance") and "base_link actuator" in d["failed"]]
    assert len(module) >= 2, designs  # rejected, and the search went on to other designs
    # the table is hit by module housings, never by a link box (a design may also miss
    # elsewhere, e.g. at a TSL the planner re-solved: that part names its own obstacle)
    assert all("table" in f for f in module), module
    assert not any("link segment" in part and "table" in part for f in module for part in f.split("; ")), module
    assert not r["as_built"]["violations"]  # the link boxes of the reported attempt clear everything
    assert not r["checks"]["clearance"]["ok"] and "base_link actuator" in r["checks"]["clearance"]["reason"]
    assert "clearance" in r["reason"]


def test_reach_minimal_design_that_cannot_move():
    """Two positions on either side of a wall, joints limited to +-1 rad: a 2-DoF arm
    reaches both but no arm can swing from one side to the other."""
    wall = {"type": "box", "name": "wall", "size": [2.0, 0.02, 3.5], "position": [1.08, 0.0, 0.25]}
    spec = TaskSpec.model_validate({
        "task_locations": [{"position": [0.3, 0.25, 0.3]}, {"position": [0.3, -0.25, 0.3]}],
        "obstacles": [wall], "dof_candidates": [2, 3], "max_starts": 12, "time_limit_s": 240,
        "bounds": {"theta": [-1.0, 1.0]}, "planning": {"time_budget_s": 1.0}})
    r = run_design(spec).result
    assert r["search"][-1]["dof"] == 2 or any(s["dof"] == 2 and s["feasible"] for s in r["search"])
    first = r["buildable_search"][0]
    assert first["dof"] == 2 and not first["feasible"] and first["failed_check"] == "motion", first
    if r["status"] == "succeeded":  # a larger arm that can move
        assert r["dof"] > 2 and _all_ok(r)
    else:
        assert "motion" in r["reason"] and not r["checks"]["motion"]["ok"]


def test_progress_within_a_dof_never_goes_back():
    # a design checked off the queue reports the fraction it was generated at, which the
    # generator has passed since (the clean-clone CI caught 0.26 -> 0.2583 on PTP_3)
    from modsynth.engine.check_queue import forward_only
    seen = []
    report = forward_only(lambda f, msg: seen.append((f, msg)))
    for f, msg in ((0.1, "a"), (0.3, "b"), (0.2, "checked"), (0.5, "c")):
        report(f, msg)
    assert seen == [(0.1, "a"), (0.3, "b"), (0.3, "checked"), (0.5, "c")]
