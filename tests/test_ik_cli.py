"""``modsynth ik`` on a generated URDF: new targets (FK of random joint values by
yourdfpy) solved by a real subprocess, the answers re-checked by yourdfpy FK."""
import json
import re
import subprocess
import sys

import numpy as np
import pytest
import yourdfpy
from scipy.spatial.transform import Rotation

from tests.modules_helpers import ROOT, paper_spec, table2_synthesis
from modsynth.engine import composition
from modsynth.engine.task import prepare_task


def modsynth(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "modsynth.worker.cli", *args], cwd=ROOT, capture_output=True,
                          text=True, timeout=120)


@pytest.fixture(scope="module")
def urdf(tmp_path_factory):
    spec = paper_spec()
    comp = composition.compose_modules(prepare_task(spec), table2_synthesis())
    path = tmp_path_factory.mktemp("ik") / "robot.urdf"
    path.write_text(composition.export_artifacts(prepare_task(spec), comp)["robot.urdf"])
    return path


def test_new_targets_are_solved_and_verified_by_yourdfpy(urdf, tmp_path):
    robot = yourdfpy.URDF.load(str(urdf))
    names = [j.name for j in robot.robot.joints if j.type in ("revolute", "continuous")]
    lims = [robot.joint_map[n].limit for n in names]  # continuous joints: one turn, as the solver takes
    lo = np.array([-np.pi if lim is None or lim.lower is None else lim.lower for lim in lims])
    hi = np.array([np.pi if lim is None or lim.upper is None else lim.upper for lim in lims])
    rng = np.random.default_rng(4)
    targets = []
    for k, q in enumerate(rng.uniform(lo, hi, (6, len(names)))):
        robot.update_cfg(dict(zip(names, q)))
        T = robot.get_transform("tool", "world")
        rpy = Rotation.from_matrix(T[:3, :3]).as_euler("xyz").tolist() if k % 2 == 0 else None
        targets.append({"position": T[:3, 3].tolist(), "orientation_rpy": rpy})
    (tmp_path / "targets.json").write_text(json.dumps(targets))
    res = modsynth("ik", str(urdf), "--targets", str(tmp_path / "targets.json"), "--budget", "1.0",
                   "--position-tolerance", "1e-5", "--orientation-tolerance", "1e-4")
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout)
    assert out["joint_names"] == names and len(out["solutions"]) == len(targets)
    assert res.stderr.count("[ik] target ") == len(targets)
    for t, s in zip(targets, out["solutions"]):
        assert s["ok"], s["message"]
        q = np.array(s["q"])
        assert np.all(q >= lo - 1e-12) and np.all(q <= hi + 1e-12)
        robot.update_cfg(dict(zip(names, q)))
        T = robot.get_transform("tool", "world")
        assert np.linalg.norm(T[:3, 3] - t["position"]) <= 1e-5
        if t["orientation_rpy"] is not None:
            R = Rotation.from_euler("xyz", t["orientation_rpy"]).as_matrix()
            assert np.arccos(np.clip((np.trace(R.T @ T[:3, :3]) - 1) / 2, -1, 1)) <= 1e-4


def test_unreachable_target_exits_1_with_its_best_iterate(urdf):
    res = modsynth("ik", str(urdf), "--position", "3", "0", "0")
    assert res.returncode == 1
    sol = json.loads(res.stdout)["solutions"][0]
    assert not sol["ok"] and sol["position_error"] > 2.0 and "budget" in sol["message"]
    # as `modsynth plan` says it (engine.replan.unreachable_reason), with the chain's reach bound
    assert re.search(r"beyond the arm's reach: 3\.\d{3} m from the base origin, the arm reaches at most 0\.\d{3} m",
                     sol["message"]), sol["message"]
    assert "beyond the arm's reach" in res.stderr


@pytest.mark.parametrize("args, says", [
    (["--position", "0.3", "0", "0.3", "--rpy", "0", "0"], "--rpy"),  # argparse: 3 values
    (["--position", "0.3", "0", "nan"], "0.position"),
    (["--position", "0.3", "0", "0.3", "--budget", "0"], "--budget"),
    (["--position", "0.3", "0", "0.3", "--seed-q", "0.1"], "--seed-q"),
    (["--position", "0.3", "0", "0.3", "--seed-q", "0.1", "nan", "0.2"], "--seed-q"),
    (["--position", "0.3", "0", "0.3", "--tip-link", "world"], "no revolute joint"),
    (["--position", "0.3", "0", "0.3", "--budget", "inf"], "--budget"),
    (["--position", "0.3", "0", "0.3", "--tip-link", "nowhere"], "nowhere"),
    (["--targets", "/nonexistent/targets.json"], "targets file not found"),
])
def test_bad_input_exits_2_naming_it(urdf, args, says):
    res = modsynth("ik", str(urdf), *args)
    assert res.returncode == 2 and says in res.stderr, res.stderr


def test_missing_urdf_exits_2():
    res = modsynth("ik", "/nonexistent/robot.urdf", "--position", "0.3", "0", "0.3")
    assert res.returncode == 2 and "urdf file not found" in res.stderr
