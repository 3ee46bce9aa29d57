"""``modsynth plan OUTDIR --targets FILE`` and ``modsynth remap OUTDIR --catalog FILE`` as real
subprocesses on the result directory of ``modsynth design`` (the paper case): exit codes, files,
and the answers re-checked with the tests' own FK and FCL."""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from modsynth.engine.spec import TaskSpec
from tests.modules_helpers import ROOT, dh_chain
from tests.planning_reference import base_pose
from tests.test_e2e_revisions import HEAVY_ONLY, LONG_LINKS, _dh, check_plan_paths, fk_targets
from tests.service_harness import DESIGN_RUN_S


def modsynth(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "modsynth.worker.cli", *args], cwd=ROOT, capture_output=True, text=True,
                          env=dict(os.environ, PYTHONPATH=str(ROOT)), timeout=DESIGN_RUN_S)


@pytest.fixture(scope="module")
def design(paper_cli, tmp_path_factory) -> Path:
    """A copy of the session's real `modsynth design examples/paper_case.json` directory
    (tests/conftest.py): plan and remap write into it, the shared one stays as designed."""
    assert paper_cli.returncode == 0, paper_cli.stderr
    out = tmp_path_factory.mktemp("design") / "out"
    shutil.copytree(paper_cli.out, out)
    return out


def test_plan_reports_unreachable_targets_by_index_and_plans_the_rest(design: Path, tmp_path: Path) -> None:
    spec = TaskSpec.model_validate_json((design / "spec.json").read_text())
    dh = _dh(json.loads((design / "result.json").read_text())["as_built"]["dh"])
    targets, _ = fk_targets(dh, spec, 3, seed=3)
    targets.append({"position": [0.0, 0.0, 3.0]})  # beyond the arm's reach
    walled = {"type": "box", "name": "wall", "size": [0.06, 0.06, 0.06], "position": targets[2]["position"]}
    obstacles = [o.model_dump(mode="json") for o in spec.obstacles] + [walled]  # TSL 2 inside a new box
    (tmp_path / "targets.json").write_text(json.dumps(targets))
    (tmp_path / "obstacles.json").write_text(json.dumps(obstacles))
    res = modsynth("plan", str(design), "--targets", str(tmp_path / "targets.json"), "--obstacles",
                   str(tmp_path / "obstacles.json"), "--out", str(tmp_path / "p"))
    assert res.returncode == 1, res.stderr
    assert "[ik" in res.stderr and "[planning" in res.stderr and "TSL 3 unreachable" in res.stderr
    plan = json.loads((tmp_path / "p" / "plan.json").read_text())
    assert plan["unreachable"] == [2, 3] and "beyond the arm's reach" in plan["targets"][3]["reason"]
    assert "collides" in plan["targets"][2]["reason"] and "wall" in plan["targets"][2]["reason"]
    assert [s["ok"] for s in plan["planning"]["segments"]] == [True, False, False]
    paths = json.loads((tmp_path / "p" / "paths.json").read_text())
    with_wall = spec.model_copy(update={"obstacles": spec.obstacles + [type(spec.obstacles[0])(**walled)]})
    assert check_plan_paths(paths, plan, targets, dh, with_wall) > 10
    base = base_pose(spec)
    for t, q in zip(targets[:2], plan["planning"]["joint_values"][:2]):  # own FK of the reported joint values
        assert np.linalg.norm(dh_chain(dh, np.array(q), base)[-1][:3, 3] - t["position"]) <= spec.position_tolerance


def test_remap_to_heavy_only_and_to_a_catalog_that_cannot_build_the_arm(design: Path, tmp_path: Path) -> None:
    (tmp_path / "heavy.json").write_text(json.dumps(HEAVY_ONLY))
    res = modsynth("remap", str(design), "--catalog", str(tmp_path / "heavy.json"), "--quiet")
    assert res.returncode == 0, res.stderr
    out = design / "remap"
    result = json.loads((out / "result.json").read_text())
    assert result["status"] == "succeeded" and set(result["modules"]["selected"]) == {"H"}
    assert {"robot.urdf", "robot.srdf", "bom.json", "bom.csv", "paths.json", "spec.json",
            "viewer.html", "plots"} <= {p.name for p in out.iterdir()}  # what design --out writes (issue 25, item 5)
    assert {"joints.png", "torques.png", "clearance.png"} <= {p.name for p in (out / "plots").iterdir()}
    units = "-".join(result["modules"]["units"])
    assert f"-DoF arm {units}" in (out / "viewer.html").read_text()  # the revision's arm (all H), not the design's
    assert json.loads((out / "spec.json").read_text())["catalog"] == HEAVY_ONLY
    (tmp_path / "long.json").write_text(json.dumps(LONG_LINKS))
    res = modsynth("remap", str(design), "--catalog", str(tmp_path / "long.json"), "--out", str(tmp_path / "r"))
    assert res.returncode == 1 and "does not meet the task: the reach check fails" in res.stderr, res.stderr
    long = json.loads((tmp_path / "r" / "result.json").read_text())
    assert long["as_built"]["violations"]
    assert not long["checks"]["reach"]["ok"]
    assert long["checks"]["reach"]["reason"] in "; ".join(long["as_built"]["violations"])


@pytest.mark.parametrize("args, message", [
    (["plan", "--targets", "{tmp}/bad_targets.json"], "task_locations.0.position"),
    (["plan", "--targets", "{tmp}/missing.json"], "targets file not found"),
    (["remap", "--catalog", "{tmp}/bad_catalog.json"], "catalog.actuators.H.mass_kg"),
    (["remap", "--catalog", "{tmp}/no_actuators.json"], "at least one actuator"),
])
def test_bad_input_exits_2_naming_the_field(design: Path, tmp_path: Path, args: list, message: str) -> None:
    (tmp_path / "bad_targets.json").write_text(json.dumps([{"position": [0.1, 0.2]}]))
    (tmp_path / "bad_catalog.json").write_text(json.dumps({"actuators": {"H": {"mass_kg": -1}}}))
    (tmp_path / "no_actuators.json").write_text(json.dumps({"actuators": {"H": None, "L": None}}))
    res = modsynth(args[0], str(design), *[a.format(tmp=tmp_path) for a in args[1:]])
    assert res.returncode == 2 and message in res.stderr, res.stderr
