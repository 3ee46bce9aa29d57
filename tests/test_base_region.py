"""Base placement as a design variable (spec ``base_region``; issue 23 item 3).

The acceptance case: two TSLs just out of reach of every arm the bounds allow from the
region's centre (refused there before any search), feasible with the base free in the
region; result.json's base_pose lies in the region, robot.urdf's base_mount is that pose,
pinocchio's FK of robot.urdf meets the TSLs (tests/job_reference.py), and the viewer's arm
and tool trace use the same base.
"""
from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
from pydantic import ValidationError
from scipy.spatial.transform import Rotation

from modsynth.engine.importers.cobra import convert_task
from modsynth.engine.limits import format_validation_error
from modsynth.engine.spec import TaskSpec
from modsynth.engine.synthesis.objective import Evaluator, make_problem
from modsynth.engine.task import prepare_task
from modsynth.worker.cli import main
from tests import timor_reference
from tests.job_reference import recheck_job

ROOT = Path(__file__).resolve().parents[1]
REGION = {"x": [0.0, 0.5], "y": [-0.2, 0.2], "yaw": [-3.14159, 3.14159]}
TASK = {"name": "base-region-1", "base_pose": {"position": [0.25, 0.0, 0.0]},
        "bounds": {"a": [0.0, 0.15], "d": [0.0, 0.15]}, "dof_candidates": [2, 3],
        "task_locations": [{"position": [1.0, 0.0, 0.2]}, {"position": [0.9, 0.2, 0.25]}],
        "obstacles": [{"type": "box", "name": "post", "position": [0.75, -0.25, 0.2], "size": [0.1, 0.1, 0.4]}]}


def _design(tmp_path: Path, spec: dict, name: str) -> tuple[int, dict, Path]:
    path, out = tmp_path / f"{name}.json", tmp_path / name
    path.write_text(json.dumps(spec))
    code = main(["design", str(path), "--out", str(out), "--quiet"])
    return code, json.loads((out / "result.json").read_text()), out


def test_a_region_makes_a_task_feasible_that_its_centre_is_not(tmp_path: Path) -> None:
    code, centre, _ = _design(tmp_path, TASK, "centre")
    assert code == 1 and centre["status"] == "infeasible" and centre["refused"] == "reach", centre["reason"]
    code, result, out = _design(tmp_path, {**TASK, "base_region": REGION}, "region")
    assert code == 0 and result["status"] == "succeeded", result["reason"]
    base = result["base_pose"]
    (x, y, z), (roll, pitch, yaw) = base["position"], base["rpy"]
    assert REGION["x"][0] <= x <= REGION["x"][1] and REGION["y"][0] <= y <= REGION["y"][1] and z == 0.0
    assert REGION["yaw"][0] <= yaw <= REGION["yaw"][1] and roll == pitch == 0.0
    files = {f: (out / f).read_text() for f in ("robot.urdf", "robot.srdf", "paths.json")}
    mount = re.search(r'<joint name="base_mount" type="fixed">.*?<origin xyz="([^"]+)" rpy="([^"]+)"/>',
                      files["robot.urdf"], re.S)
    assert np.allclose([float(v) for v in mount.group(1).split()], base["position"], atol=1e-12)
    assert np.allclose([float(v) for v in mount.group(2).split()], base["rpy"], atol=1e-12)
    spec = TaskSpec.model_validate({**TASK, "base_region": REGION}).model_dump()
    recheck_job(spec, result, files, tmp_path)  # pinocchio FK of robot.urdf reaches both TSLs, clear, held
    page = (out / "viewer.html").read_text()
    data = json.loads(re.search(r'<script type="application/json" id="modsynth-data">(.*?)</script>', page,
                                re.S).group(1))
    assert f'<origin xyz="{mount.group(1)}" rpy="{mount.group(2)}"/>' in data["urdf"]  # the viewer's arm: same base
    assert main(["export", str(out), "--moveit", str(tmp_path / "ws")]) == 0  # the MoveIt package's URDF too
    pkg_urdf = next((tmp_path / "ws").glob("*_moveit_config/config/*.urdf")).read_text()
    assert f'<origin xyz="{mount.group(1)}" rpy="{mount.group(2)}"/>' in pkg_urdf
    trace = np.asarray(data["path"]["trace"])
    assert np.linalg.norm(trace[0] - TASK["task_locations"][0]["position"]) <= 0.01 + 1e-5  # drawn from that base
    assert np.linalg.norm(trace[-1] - TASK["task_locations"][1]["position"]) <= 0.01 + 1e-5


def test_the_base_variables_have_exact_jacobians() -> None:
    spec = TaskSpec.model_validate({**TASK, "base_pose": {"position": [0.1, 0.0, 0.0], "rpy": [0.1, -0.2, 0.3]},
                                    "base_region": {"x": [0.0, 0.3], "y": [-0.2, 0.2], "yaw": [-1.0, 1.0]},
                                    "task_locations": [{"position": [0.3, 0.1, 0.2], "orientation_rpy": [0.3, -0.4, 1.0]},
                                                       {"position": [0.1, 0.2, 0.3]}]})
    prob = make_problem(prepare_task(spec), 3, with_base=True)
    ev = Evaluator(prob)
    assert prob.nb == 4 and prob.nx == 3 * 3 + 2 * 3 + 4
    x = np.random.default_rng(0).uniform(prob.lo, prob.hi)
    _, J = ev.pose(x)
    _, G = ev.clearance(x)
    h = 1e-7
    for i in range(prob.nx):
        xp, xm = x.copy(), x.copy()
        xp[i] += h
        xm[i] -= h
        assert np.allclose(J[:, i], (ev.residual(xp) - ev.residual(xm)) / (2 * h), atol=1e-4 * max(1, np.abs(J).max()))
        assert np.allclose(G[:, i], (ev.clearance(xp)[0] - ev.clearance(xm)[0]) / (2 * h), atol=1e-5)


@pytest.mark.parametrize("region, field, words", [
    ({"x": [0.3, 0.5]}, "base_region", "base_pose's x is outside the region"),
    ({"x": [0.5, 0.0]}, "base_region.x", "lo < hi"),
    ({}, "base_region.x", "give at least one"),
])
def test_a_bad_region_names_the_field(region: dict, field: str, words: str) -> None:
    with pytest.raises(ValidationError) as e:
        TaskSpec.model_validate({**TASK, "base_region": region})
    text = format_validation_error(e.value)
    assert f"{field}: " in text and words in text, text


def test_cobra_base_tolerance_is_the_largest_region_inside_it() -> None:
    """basePlacement within world x, y bands, an N_z band, N_x containing 0 and Theta_R: every
    base of the region meets CoBRA's tolerance by Timor's definitions (sampled); a task
    without basePlacement gets a stated region."""
    t = json.loads((ROOT / "tests" / "data" / "cobra" / "own" / "cycle_1.json").read_text())
    nominal = [[0, -1, 0, 0.1], [1, 0, 0, 0.0], [0, 0, 1, 0.0], [0, 0, 0, 1]]
    proj = ["x", "y", "N_z", "N_x", "Theta_R"]
    tol = [[-0.1, 0.2], [-0.05, 0.05], [-0.5, 0.4], [-0.1, 0.1], [0, 0.45]]
    frames = ["world", "world", "nominal", "nominal", "nominal"]
    for c in t["constraints"]:
        if c["type"] == "basePlacement":
            c["pose"] = {"nominal": nominal, "toleranceProjection": proj, "tolerance": tol, "toleranceFrame": frames}
    spec = convert_task(t, lambda *_: b"")
    region = spec["base_region"]
    assert region["x"] == pytest.approx([0.0, 0.3]) and region["y"] == pytest.approx([-0.05, 0.05])
    assert region["yaw"] == pytest.approx([np.pi / 2 - 0.45, np.pi / 2 + 0.4])  # N_z and Theta_R together
    model = TaskSpec.model_validate(spec)
    rng = np.random.default_rng(0)
    bounds = [{"projection": p, "interval": iv, "frame": f} for p, iv, f in zip(proj, tol, frames)]
    for _ in range(300):
        x, y, yaw = (rng.uniform(*region[k]) for k in ("x", "y", "yaw"))
        T = np.eye(4)
        T[:3, :3] = Rotation.from_euler("xyz", [*model.base_pose.rpy[:2], yaw]).as_matrix()
        T[:3, 3] = [x, y, model.base_pose.position[2]]
        assert timor_reference.valid(np.asarray(nominal, float), T, bounds)
    t["constraints"] = [c for c in t["constraints"] if c["type"] != "basePlacement"]
    spec = convert_task(t, lambda *_: b"")
    assert spec["base_region"] == {"yaw": [-np.pi, np.pi], "x": [-0.35, 0.45], "y": [0.0, 0.45]}
    assert spec["base_pose"]["position"] == pytest.approx([0.05, 0.225, 0.0]) and spec["base_pose"]["rpy"] == [0, 0, 0]
    assert "no basePlacement, so CoBRA leaves the base free" in spec["description"]


def test_import_without_base_placement_warns(tmp_path: Path, capsys) -> None:
    t = json.loads((ROOT / "tests" / "data" / "cobra" / "own" / "cycle_1.json").read_text())
    t["constraints"] = [c for c in t["constraints"] if c["type"] != "basePlacement"]
    (tmp_path / "t.json").write_text(json.dumps(t))
    assert main(["import-cobra", str(tmp_path / "t.json"), "--out", str(tmp_path / "s.json")]) == 0
    assert "warning: The task has no basePlacement" in capsys.readouterr().err
    assert json.loads((tmp_path / "s.json").read_text())["base_region"]["x"] == [-0.35, 0.45]


def test_a_bound_the_region_cannot_express_pins_what_it_depends_on() -> None:
    """world x free in [-0.5, 0.5] but r_cyl <= 0.1 too: a region box would leave the
    cylinder, so the position stays at the nominal (noted) and only the yaw is free."""
    from modsynth.engine.importers.cobra_base import placement_region

    notes: list[str] = []
    region = placement_region([("x", -0.5, 0.5, "world"), ("r_cyl", 0.0, 0.1, "world"),
                               ("N_z", -0.3, 0.3, "world")], np.eye(4), notes, "bp")
    assert region == {"yaw": [-0.3, 0.3]} and "r_cyl keep the base's position at the nominal" in notes[0]
    notes = []
    assert placement_region([("x", -0.5, 0.5, "world"), ("N_y", 0.1, 0.3, "world"), ("N_z", -0.3, 0.3, "world")],
                            np.eye(4), notes, "bp") == {"x": [-0.5, 0.5]}  # N_y without the nominal: yaw pinned
