"""The URDF of the composition against yourdfpy, pinocchio and check_urdf."""
import shutil
import subprocess
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest
import yourdfpy

from modsynth.engine.composition import compose

from tests.modules_helpers import dh_chain, paper_spec, pin_q, table2_synthesis
from modsynth.engine.task import prepare_task


def ensure_check_urdf() -> str:
    """Path of check_urdf, installing liburdfdom-tools (Debian) when it is missing."""
    if shutil.which("check_urdf") is None:
        subprocess.run("apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "
                       "liburdfdom-tools", shell=True, check=False, capture_output=True, timeout=300)
    path = shutil.which("check_urdf")
    assert path, "check_urdf (liburdfdom-tools) is not installed and could not be installed"
    return path


@pytest.fixture(scope="module")
def table2(tmp_path_factory):
    """Table 2 on the paper task with a tilted, offset base and a payload."""
    spec = paper_spec(payload_kg=0.3, base_pose={"position": [0.05, -0.02, 0.01], "rpy": [0.02, -0.03, 0.4]})
    fields, files = compose(prepare_task(spec), table2_synthesis())
    path = tmp_path_factory.mktemp("urdf") / "robot.urdf"
    path.write_text(files["robot.urdf"])
    return spec, fields, files, path


def _expected(spec, fields):
    ab = fields["as_built"]
    dh = np.array([[r["a"], r["alpha"], r["d"]] for r in ab["dh"]])
    base = np.eye(4)
    c, s = np.cos, np.sin
    r, p, y = spec.base_pose.rpy
    Rx = np.array([[1, 0, 0], [0, c(r), -s(r)], [0, s(r), c(r)]])
    Ry = np.array([[c(p), 0, s(p)], [0, 1, 0], [-s(p), 0, c(p)]])
    Rz = np.array([[c(y), -s(y), 0], [s(y), c(y), 0], [0, 0, 1]])
    base[:3, :3] = Rz @ Ry @ Rx
    base[:3, 3] = spec.base_pose.position
    return dh, np.array(ab["joint_values"]), base


def test_fk_yourdfpy_and_pinocchio_equal_dh_chain(table2):
    spec, fields, _, path = table2
    dh, theta, base = _expected(spec, fields)
    robot = yourdfpy.URDF.load(str(path), load_meshes=False, build_collision_scene_graph=False)
    model = pin.buildModelFromUrdf(str(path))
    data = model.createData()
    assert robot.validate() and robot.actuated_joint_names == ["joint_1", "joint_2", "joint_3"]
    assert model.nv == 3
    for q in theta:
        F = dh_chain(dh, q, base)
        robot.update_cfg(q)
        pin.framesForwardKinematics(model, data, pin_q(model, q))
        for i in range(1, 4):  # joint i+1's frame = F_i; the tool = F_3
            link = "tool" if i == 3 else f"link_{i + 1}"
            T_yd = robot.get_transform(link, "world")
            T_pin = data.oMf[model.getFrameId(link)].homogeneous
            if link != "tool":  # link_{i+1} = F_i Rz(q_{i+1})
                rz = np.eye(4)
                rz[:2, :2] = [[np.cos(q[i]), -np.sin(q[i])], [np.sin(q[i]), np.cos(q[i])]]
                T_yd, T_pin = T_yd @ np.linalg.inv(rz), T_pin @ np.linalg.inv(rz)
            np.testing.assert_allclose(T_yd[:3, 3], F[i][:3, 3], atol=1e-9)
            np.testing.assert_allclose(T_pin[:3, 3], F[i][:3, 3], atol=1e-9)
            np.testing.assert_allclose(T_pin[:3, :3], F[i][:3, :3], atol=1e-9)


def test_pinocchio_gravity_equals_reported_torques(table2):
    spec, fields, _, path = table2
    _, theta, _ = _expected(spec, fields)
    model = pin.buildModelFromUrdf(str(path))
    data = model.createData()
    model.gravity.linear = np.array([0.0, 0.0, -9.81])
    mods = fields["modules"]
    sel = next(c for c in mods["combinations"] if c["variants"] == mods["selected"])
    for q, tau in zip(theta, sel["torques_nm"]):
        np.testing.assert_allclose(pin.computeGeneralizedGravity(model, data, pin_q(model, q)), tau, atol=1e-6)
    total = sum(model.inertias[i].mass for i in range(1, model.njoints))
    assert total == pytest.approx(sel["mass_kg"] + spec.payload_kg - _base_mass(path), abs=1e-12)


def _base_mass(path) -> float:
    root = ET.parse(path).getroot()
    return float(root.find("link[@name='base_link']/inertial/mass").get("value"))


def test_limits_inertials_and_names(table2):
    spec, fields, _, path = table2
    root = ET.parse(path).getroot()
    links = {l.get("name") for l in root.findall("link")}
    assert {"world", "base_link", "link_1", "link_2", "link_3", "tool", "payload"} == links
    variants = fields["modules"]["selected"]
    spec_rpm = {"H": (12.2, 30.5), "L": (20.3, 6.8)}  # paper Table 1
    for i, v in enumerate(variants, start=1):
        j = root.find(f"joint[@name='joint_{i}']")
        # bounds.theta = [-pi, pi] spans a whole turn: a continuous joint, no position limits
        assert j.get("type") == "continuous" and j.find("axis").get("xyz") == "0 0 1"
        lim = j.find("limit")
        assert lim.get("lower") is None and lim.get("upper") is None
        assert float(lim.get("velocity")) == pytest.approx(spec_rpm[v][0] * 2 * np.pi / 60, rel=1e-15)
        assert float(lim.get("effort")) == spec_rpm[v][1]
    kinds = {g.tag for g in root.iter() if g.tag in ("box", "cylinder")}
    assert kinds == {"box", "cylinder"}
    assert float(root.find("link[@name='payload']/inertial/mass").get("value")) == 0.3


def test_check_urdf_accepts(table2):
    _, _, _, path = table2
    exe = ensure_check_urdf()
    res = subprocess.run([exe, str(path)], capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stdout + res.stderr
    assert "Successfully Parsed XML" in res.stdout


def test_limited_range_gives_revolute_joints(tmp_path):
    spec = paper_spec(bounds={"theta": [-2.5, 2.0]})
    _, files = compose(prepare_task(spec), table2_synthesis())
    root = ET.fromstring(files["robot.urdf"])
    for j in root.findall("joint[@type='revolute']"):
        lim = j.find("limit")
        assert (float(lim.get("lower")), float(lim.get("upper"))) == (-2.5, 2.0)
    assert len(root.findall("joint[@type='revolute']")) == 3
    assert not root.findall("joint[@type='continuous']")
    path = tmp_path / "r.urdf"
    path.write_text(files["robot.urdf"])
    assert pin.buildModelFromUrdf(str(path)).nq == 3
