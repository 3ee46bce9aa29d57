"""A TSL that returns to an earlier TSL's joint values (spec ``returns_to``, CoBRA ``returnTo``).

The end-to-end case designs tests/data/cobra/own/cycle_1.json (three reach goals around a
crate, then ``returnTo`` without ``returnToGoal``: back to where the cycle started) through
the CLI, and re-checks the files apart from the engine: the last timed state of paths.json
is the first one (CoBRA's epsilon, 1e-4 rad in L2), and tests/job_reference.py's pinocchio
re-check passes.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from pydantic import ValidationError

from modsynth.engine.limits import format_validation_error
from modsynth.engine.spec import TaskSpec
from modsynth.engine.importers.cobra import convert_task
from modsynth.worker.cli import main
from tests.job_reference import recheck_job

ROOT = Path(__file__).resolve().parents[1]
CYCLE = ROOT / "tests" / "data" / "cobra" / "own" / "cycle_1.json"
A = {"position": [0.3, 0.0, 0.2], "orientation_rpy": [0.0, 1.0, 0.0], "orientation_tolerance": 0.05}
B = {"position": [0.2, 0.1, 0.2]}


def test_a_return_takes_the_pose_and_tolerances_of_its_tsl() -> None:
    s = TaskSpec.model_validate({"task_locations": [A, B, {"returns_to": 0, "dwell_s": 1.0}, {"returns_to": 2}]})
    back = s.task_locations[2]
    assert (back.position, back.orientation_rpy, back.orientation_tolerance, back.dwell_s) == \
        (A["position"], A["orientation_rpy"], 0.05, 1.0)
    assert s.return_sources == [None, None, 0, 0]  # a return to a return repeats the first
    assert TaskSpec.model_validate_json(s.model_dump_json()) == s  # the stored spec validates again


@pytest.mark.parametrize("tsl, field, words", [
    ({"returns_to": 2}, "task_locations.2.returns_to", "must be the index of an earlier TSL (0..1), got 2"),
    ({"returns_to": -1}, "task_locations.2.returns_to", "earlier TSL"),
    ({"returns_to": 0, "position": [1.0, 1.0, 1.0]}, "task_locations.2.position", "takes TSL 0's pose"),
    ({"returns_to": 1, "orientation_rpy": [0.0, 0.0, 1.0]}, "task_locations.2.orientation_rpy", "TSL 1's value"),
])
def test_a_bad_return_names_the_field(tsl: dict, field: str, words: str) -> None:
    with pytest.raises(ValidationError) as e:
        TaskSpec.model_validate({"task_locations": [A, B, tsl]})
    assert f"{field}: " in format_validation_error(e.value) and words in format_validation_error(e.value)


def test_cobra_return_to_the_start_or_a_goal() -> None:
    t = json.loads(CYCLE.read_text())
    spec = convert_task(t, lambda *_: b"")
    assert [x.get("returns_to") for x in spec["task_locations"]] == [None, None, None, 0]
    t["goals"][-1]["returnToGoal"] = "2"
    assert convert_task(t, lambda *_: b"")["task_locations"][-1] == {"returns_to": 1}
    t["goals"].insert(0, {"ID": "0", "type": "returnTo"})
    t["constraints"] = [c for c in t["constraints"] if c["type"] != "allGoalsFulfilledInOrder"]
    with pytest.raises(ValueError, match=r"goals\[0\] \(ID '0', type 'returnTo'\): a returnTo before any reach"):
        convert_task(t, lambda *_: b"")


def test_cycle_designs_and_ends_where_it_started(tmp_path: Path) -> None:
    spec_path, out = tmp_path / "spec.json", tmp_path / "out"
    assert main(["import-cobra", str(CYCLE), "--out", str(spec_path)]) == 0
    assert main(["design", str(spec_path), "--out", str(out), "--quiet"]) == 0
    result = json.loads((out / "result.json").read_text())
    assert result["status"] == "succeeded", result["reason"]
    assert all(c["ok"] for c in result["checks"].values()), result["checks"]
    assert "segment 2->3 ends at TSL 0's joint values" in result["checks"]["motion"]["reason"]
    files = {f: (out / f).read_text() for f in ("robot.urdf", "robot.srdf", "paths.json")}
    segs = json.loads(files["paths.json"])["segments"]
    first, last = np.asarray(segs[0]["points"][0]["q"]), np.asarray(segs[-1]["points"][-1]["q"])
    assert segs[-1]["returns_to"] == 0 and segs[-1]["to"] == 3
    assert np.linalg.norm(last - first) <= 1e-4  # CoBRA's returnTo: L2 of the joint values
    assert np.linalg.norm(np.asarray(segs[-1]["points"][-1]["qd"])) <= 1e-4  # at rest, as at the start
    spec = json.loads(spec_path.read_text())
    recheck_job(TaskSpec.model_validate(spec).model_dump(), result, files, tmp_path)
    assert main(["export", str(out)]) == 0
    traj = json.loads((out / "trajectories.json").read_text())["segments"]
    assert traj[-1]["returns_to"] == 0
    assert traj[-1]["joint_trajectory"]["points"][-1]["positions"] == segs[-1]["points"][-1]["q"]
    # re-planning the arm for other TSLs (two of the design's, then back) keeps the return:
    # the plan ends at TSL 0's branch
    keys = ("position", "orientation_rpy", "orientation_tolerance", "position_tolerance")
    targets = tmp_path / "targets.json"
    targets.write_text(json.dumps({"task_locations": [
        {k: spec["task_locations"][j][k] for k in keys} for j in (0, 2)] + [{"returns_to": 0}]}))
    assert main(["plan", str(out), "--targets", str(targets), "--quiet"]) == 0
    plan = json.loads((out / "plan" / "plan.json").read_text())
    assert plan["status"] == "succeeded", plan["reason"]
    psegs = json.loads((out / "plan" / "paths.json").read_text())["segments"]
    assert psegs[-1]["returns_to"] == 0
    assert np.linalg.norm(np.asarray(psegs[-1]["points"][-1]["q"]) - psegs[0]["points"][0]["q"]) <= 1e-4
