"""The MoveIt 2 package of ``modsynth design --moveit``: its layout against the Setup
Assistant's sources in moveit/moveit2, every file parsed, joint names and limits checked
against the URDF (yourdfpy, an XML walk), the catalog and the spec, not the exporter."""
from __future__ import annotations

import ast
import json
import math
import re
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
import yaml
from tests.service_harness import DESIGN_RUN_S

ROOT = Path(__file__).resolve().parent.parent
#: a 2-TSL task among a box and a mesh: designs in about 3 s
SPEC = {"name": "moveit export", "task_locations": [{"position": [0.3, 0.0, 0.3]}, {"position": [0.1, 0.3, 0.4]}],
        "dof_candidates": [2, 3], "max_starts": 16,
        "planning": {"acceleration_limit": 1.5},
        "obstacles": [{"type": "box", "name": "big crate", "size": [0.1, 0.2, 0.3], "position": [-0.5, -0.5, 0.2],
                       "rpy": [0.1, 0.2, 0.3]},
                      {"type": "mesh", "name": "tetra", "vertices": [[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0], [0, 0, 0.1]],
                       "faces": [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]], "position": [0.5, -0.4, 0.1],
                       "rpy": [0.0, 0.0, 1.0]}]}
ROBOT = "modsynth_moveit_export"
PREFIX = "moveit_export_"  # --prefix alone: the design's name as a ROS name, then "_"

# Where each file and its top-level keys come from: moveit/moveit2 at commit
# 8fcb5d2327767af3c764b1348a69a9b74c5efd18 (paths in that repository).  SA = moveit_setup_assistant.
MOVEIT2 = "moveit/moveit2@8fcb5d2327767af3c764b1348a69a9b74c5efd18"
SETUP_ASSISTANT_YAML = {
    # SA/moveit_setup_framework/src/package_settings_config.cpp (writeYaml: one key per configured
    # config, each config's saveToYaml: urdf_config.cpp, srdf_config.cpp, package_settings_config.cpp,
    # SA/moveit_setup_controllers/src/control_xacro_config.cpp)
    ".setup_assistant": {"moveit_setup_assistant_config": {"urdf": {"package", "relative_path"},
                                                           "srdf": {"relative_path"},
                                                           "package_settings": {"author_name", "author_email",
                                                                                "generated_timestamp"},
                                                           "control_xacro": {"command", "state"}}},
    # SA/moveit_setup_srdf_plugins/src/group_meta_config.cpp (GeneratedGroupMetaConfig::writeYaml)
    "config/kinematics.yaml": {"arm": {"kinematics_solver", "kinematics_solver_search_resolution",
                                       "kinematics_solver_timeout"}},
    # SA/moveit_setup_framework/src/srdf_config.cpp (GeneratedJointLimits::writeYaml)
    "config/joint_limits.yaml": {"default_velocity_scaling_factor": None, "default_acceleration_scaling_factor": None,
                                 "joint_limits": None},
    # moveit_configs_utils/default_configs/ompl_planning.yaml (the Setup Assistant for MoveIt 2 leaves
    # it to MoveItConfigsBuilder) and .../ompl_defaults.yaml (planner_configs)
    "config/ompl_planning.yaml": {"planning_plugins": None, "request_adapters": None, "response_adapters": None,
                                  "planner_configs": None, "arm": None},
    # SA/moveit_setup_controllers/src/moveit_controllers_config.cpp (GeneratedControllersConfig::writeYaml;
    # trajectory_execution only when parameters are set)
    "config/moveit_controllers.yaml": {"moveit_controller_manager": None,
                                       "moveit_simple_controller_manager": {"controller_names", "arm_controller"}},
    # SA/moveit_setup_controllers/src/ros2_controllers_config.cpp (GeneratedControllersConfig::writeYaml)
    "config/ros2_controllers.yaml": {"controller_manager": {"ros__parameters"}, "arm_controller": {"ros__parameters"}},
    # SA/moveit_setup_controllers/src/control_xacro_config.cpp (GeneratedInitialPositions::writeYaml)
    "config/initial_positions.yaml": {"initial_positions": None},
    # SA/moveit_setup_framework/templates/config/pilz_cartesian_limits.yaml
    "config/pilz_cartesian_limits.yaml": {"cartesian_limits": {"max_trans_vel", "max_trans_acc", "max_trans_dec",
                                                               "max_rot_vel"}},
}
# keys modsynth adds to what the Setup Assistant writes, with where they are read
EXTRA_KEYS = {
    # moveit_kinematics/kdl_kinematics_plugin/src/kdl_kinematics_parameters.yaml (arms with < 6 joints)
    "config/kinematics.yaml.arm": {"position_only_ik"},
}
SETUP_ASSISTANT_OTHER = {
    "package.xml": "SA/moveit_setup_framework/templates/package.xml.template",
    "CMakeLists.txt": "SA/moveit_setup_framework/templates/CMakeLists.txt",
    # moveit_configs_utils/moveit_configs_utils/moveit_configs_builder.py: config/<robot>.urdf when the
    # .setup_assistant names it, config/<robot>.srdf
    f"config/{ROBOT}.urdf": "moveit_configs_utils/moveit_configs_utils/moveit_configs_builder.py",
    f"config/{ROBOT}.srdf": "moveit_configs_utils/moveit_configs_utils/moveit_configs_builder.py",
}
# SA/moveit_setup_app_plugins/src/launches.cpp (the launch bundles), each file from
# SA/moveit_setup_app_plugins/templates/launch/generic.launch.py.template (calls generate_<name>_launch)
LAUNCHES = ["rsp", "moveit_rviz", "move_group", "static_virtual_joint_tfs", "spawn_controllers", "demo",
            "setup_assistant", "warehouse_db"]
# package.xml.template's elements; CMakeLists.txt's commands
PACKAGE_XML_TAGS = {"name", "version", "description", "maintainer", "license", "buildtool_depend", "exec_depend",
                    "export"}
CMAKE_COMMANDS = {"cmake_minimum_required", "project", "find_package", "ament_package", "install"}


def run_design(out: Path, moveit: Path) -> subprocess.CompletedProcess:
    """``modsynth design SPEC --out out --moveit moveit`` in a real process."""
    spec = out.parent / "spec.json"
    spec.write_text(json.dumps(SPEC))
    return subprocess.run([sys.executable, "-m", "modsynth.worker.cli", "design", str(spec), "--out", str(out), "--moveit",
                           str(moveit), "--prefix", "--quiet"], cwd=ROOT, capture_output=True, text=True, timeout=DESIGN_RUN_S)


@pytest.fixture(scope="module")
def design(moveit_cli) -> tuple[Path, Path]:
    """The session's one real run of :func:`run_design` (tests/conftest.py); read only."""
    assert moveit_cli.returncode == 0, moveit_cli.stderr
    assert f"{ROBOT}_moveit_config -> {moveit_cli.pkg}" in moveit_cli.stderr
    return moveit_cli.out, moveit_cli.pkg


def _yaml(pkg: Path, name: str):
    return yaml.safe_load((pkg / name).read_text())


def _keys_match(doc, expected, where: str) -> None:
    assert isinstance(doc, dict), where
    extra = EXTRA_KEYS.get(where, set())
    assert set(doc) - extra == set(expected), f"{where}: {sorted(doc)} != {sorted(expected)}"
    if isinstance(expected, dict):
        for k, sub in expected.items():
            if sub is not None:
                _keys_match(doc[k], sub, f"{where}.{k}")


def test_files_and_keys_are_the_setup_assistants(design) -> None:
    _, pkg = design
    files = {str(p.relative_to(pkg)) for p in pkg.rglob("*") if p.is_file()}
    expected = {*SETUP_ASSISTANT_YAML, *SETUP_ASSISTANT_OTHER, *(f"launch/{n}.launch.py" for n in LAUNCHES)}
    # beyond the Setup Assistant's: the obstacles' scene and the design's planned (and followed) segments
    assert files == expected | {f"config/{ROBOT}.scene", "config/trajectories.json"}, \
        f"vs the Setup Assistant ({MOVEIT2}): {files ^ expected}"
    for name, keys in SETUP_ASSISTANT_YAML.items():
        _keys_match(_yaml(pkg, name), keys, name)
    xml = ET.parse(pkg / "package.xml").getroot()
    assert xml.tag == "package" and xml.get("format") == "3"
    assert {c.tag for c in xml} == PACKAGE_XML_TAGS
    assert xml.findtext("name") == f"{ROBOT}_moveit_config"
    cmake = (pkg / "CMakeLists.txt").read_text()
    assert set(re.findall(r"^(\w+)\(", cmake, re.M)) == CMAKE_COMMANDS
    assert f"project({ROBOT}_moveit_config)" in cmake
    for n in LAUNCHES:  # each builds the configs and returns moveit_configs_utils' launch of its name
        tree = ast.parse((pkg / f"launch/{n}.launch.py").read_text())
        calls = {c.func.id for c in ast.walk(tree) if isinstance(c, ast.Call) and isinstance(c.func, ast.Name)}
        assert {"MoveItConfigsBuilder", f"generate_{n}_launch"} <= calls, n
        assert any(isinstance(f, ast.FunctionDef) and f.name == "generate_launch_description" for f in tree.body)
    setup = _yaml(pkg, ".setup_assistant")["moveit_setup_assistant_config"]
    assert (pkg / setup["urdf"]["relative_path"]).is_file() and (pkg / setup["srdf"]["relative_path"]).is_file()


def test_every_yaml_and_xml_parses(design) -> None:
    _, pkg = design
    for p in pkg.rglob("*"):
        if p.suffix == ".yaml" or p.name == ".setup_assistant":
            assert isinstance(yaml.safe_load(p.read_text()), dict), p
        elif p.suffix in (".xml", ".urdf", ".srdf"):
            ET.parse(p)
    if shutil.which("check_urdf"):  # urdfdom's own parser (liburdfdom-tools, installed by make setup)
        r = subprocess.run(["check_urdf", str(pkg / f"config/{ROBOT}.urdf")], capture_output=True, text=True)
        assert r.returncode == 0 and "Successfully Parsed XML" in r.stdout, r.stdout + r.stderr


def _chain_joints(urdf_path: Path, base: str, tip: str) -> list[str]:
    """The moving joints from ``base`` to ``tip`` in the URDF's tree (yourdfpy)."""
    import yourdfpy

    robot = yourdfpy.URDF.load(str(urdf_path), load_meshes=False, build_scene_graph=False).robot
    by_child = {j.child: j for j in robot.joints}
    out, link = [], tip
    while link != base:
        assert link in by_child, f"{base} is not an ancestor of {tip}"
        j = by_child[link]
        if j.type != "fixed":
            out.append(j.name)
        link = j.parent
    return out[::-1]


def test_joint_names_agree_and_the_srdf_chain_is_the_urdf_tree(design) -> None:
    import yourdfpy

    out, pkg = design
    urdf = pkg / f"config/{ROBOT}.urdf"
    actuated = yourdfpy.URDF.load(str(urdf), load_meshes=False, build_scene_graph=False).actuated_joint_names
    srdf = ET.parse(pkg / f"config/{ROBOT}.srdf").getroot()
    chain = srdf.find("group[@name='arm']/chain")
    assert _chain_joints(urdf, chain.get("base_link"), chain.get("tip_link")) == actuated
    states = [[j.get("name") for j in s.iter("joint")] for s in srdf.iter("group_state")]
    ros2 = _yaml(pkg, "config/ros2_controllers.yaml")
    moveit = _yaml(pkg, "config/moveit_controllers.yaml")["moveit_simple_controller_manager"]
    control = ET.parse(urdf).getroot().find("ros2_control")
    named = {**{f"SRDF group state {k}": names for k, names in enumerate(states)},
             "joint_limits.yaml": list(_yaml(pkg, "config/joint_limits.yaml")["joint_limits"]),
             "ros2_controllers.yaml": ros2["arm_controller"]["ros__parameters"]["joints"],
             "moveit_controllers.yaml": moveit["arm_controller"]["joints"],
             "initial_positions.yaml": list(_yaml(pkg, "config/initial_positions.yaml")["initial_positions"]),
             "<ros2_control>": [j.get("name") for j in control.findall("joint")]}
    for where, names in named.items():
        assert names == actuated, f"{where}: {names} != URDF {actuated}"
    assert len(actuated) == json.loads((out / "result.json").read_text())["dof"]


def test_ros2_control_block_has_one_interface_per_joint_starting_at_the_first_tsl(design) -> None:
    out, pkg = design
    control = ET.parse(pkg / f"config/{ROBOT}.urdf").getroot().findall("ros2_control")
    assert len(control) == 1 and control[0].findtext("hardware/plugin") == "mock_components/GenericSystem"
    q0 = json.loads((out / "paths.json").read_text())["segments"][0]["points"][0]["q"]
    initial = _yaml(pkg, "config/initial_positions.yaml")["initial_positions"]
    for j, q in zip(control[0].findall("joint"), q0):
        assert [c.get("name") for c in j.findall("command_interface")] == ["position"]
        assert [s.get("name") for s in j.findall("state_interface")] == ["position", "velocity"]
        assert float(j.findtext("state_interface/param[@name='initial_value']")) == pytest.approx(q, abs=1e-12)
        assert initial[j.get("name")] == pytest.approx(q, abs=1e-12)
    # the rest of the URDF is the design's robot.urdf, unchanged
    body = (pkg / f"config/{ROBOT}.urdf").read_text()
    assert re.sub(r"\s*<ros2_control.*</ros2_control>", "", body, flags=re.S) == (out / "robot.urdf").read_text()
    assert (pkg / f"config/{ROBOT}.srdf").read_text() == (out / "robot.srdf").read_text()


def test_velocity_limits_are_the_actuators_and_acceleration_the_specs(design) -> None:
    out, pkg = design
    catalog = json.loads((ROOT / "engine/data/catalog.json").read_text())
    units = json.loads((out / "result.json").read_text())["modules"]["units"]  # e.g. ["L3", "L4"]
    limits = _yaml(pkg, "config/joint_limits.yaml")["joint_limits"]
    urdf = {j.get("name"): float(j.find("limit").get("velocity"))
            for j in ET.parse(pkg / f"config/{ROBOT}.urdf").getroot().iter("joint") if j.find("limit") is not None}
    assert len(limits) == len(units)
    for (name, lim), unit in zip(limits.items(), units):
        rad_s = catalog["actuators"][unit[0]]["no_load_speed_rpm"] * 2 * math.pi / 60
        assert lim["has_velocity_limits"] is True and lim["max_velocity"] == pytest.approx(rad_s, rel=1e-12)
        assert urdf[name] == pytest.approx(rad_s, rel=1e-12)
        assert lim["has_acceleration_limits"] is True and lim["max_acceleration"] == SPEC["planning"]["acceleration_limit"]


def test_kinematics_is_kdl_with_trac_ik_documented(design) -> None:
    _, pkg = design
    text = (pkg / "config/kinematics.yaml").read_text()
    arm = yaml.safe_load(text)["arm"]
    assert arm["kinematics_solver"] == "kdl_kinematics_plugin/KDLKinematicsPlugin"  # ships with moveit_kinematics
    assert arm["position_only_ik"] is True  # a 2-DoF arm reaches positions only
    assert "trac_ik_kinematics_plugin/TRAC_IKKinematicsPlugin" in text  # the option, in a comment
    assert "TRAC_IKKinematicsPlugin" in (ROOT / "docs" / "ros.md").read_text()
    ompl = _yaml(pkg, "config/ompl_planning.yaml")
    assert ompl["arm"]["default_planner_config"] in ompl["planner_configs"]
    assert ompl["planner_configs"]["RRTConnect"]["type"] == "geometric::RRTConnect"  # the spec's default planner
    exec_deps = {e.text for e in ET.parse(pkg / "package.xml").getroot().iter("exec_depend")}
    assert {"moveit_kinematics", "moveit_ros_move_group", "moveit_configs_utils"} <= exec_deps


def test_export_command_writes_the_same_package(design, tmp_path: Path) -> None:
    out, pkg = design
    r = subprocess.run([sys.executable, "-m", "modsynth.worker.cli", "export", str(out), "--out", str(tmp_path / "t"),
                        "--moveit", str(tmp_path / "pkg")], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert [p.name for p in (tmp_path / "pkg").iterdir()] == [pkg.name]  # DIR/<robot>_moveit_config, as the zip
    for p in pkg.rglob("*"):
        if p.is_file() and p.name != ".setup_assistant":  # that one holds the time of writing
            assert (tmp_path / "pkg" / pkg.name / p.relative_to(pkg)).read_text() == p.read_text(), p
    missing = subprocess.run([sys.executable, "-m", "modsynth.worker.cli", "export", str(tmp_path / "nothing")], cwd=ROOT,
                             capture_output=True, text=True, timeout=120)
    assert missing.returncode == 2 and "paths.json" in missing.stderr


def test_the_exporters_load_no_web_or_database_layer() -> None:
    """Like tests/test_layering.py, for the export modules."""
    code = ("import sys\nimport engine.export.moveit, engine.export.moveit_scene, engine.export.trajectories, worker.exports\n"
            "print(','.join(sorted(k for k in sys.modules if k.split('.')[0] in ('fastapi', 'sqlalchemy', 'starlette'))))")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0 and out.stdout.strip() == "", out.stdout + out.stderr


# ---- issue 25, item 7: virtual joint, end effector, prefixed names, the scene in demo.launch ----


def _root_link(urdf: ET.Element) -> str:
    children = {j.find("child").get("link") for j in urdf.findall("joint")}
    [root] = [e.get("name") for e in urdf.findall("link") if e.get("name") not in children]
    return root


def test_srdf_mounts_the_root_on_world_and_names_the_end_effector(design) -> None:
    """The rules MoveIt applies when it loads them: srdfdom (src/model.cpp, loadVirtualJoints,
    loadEndEffectors: the child link and the parent link exist, the group exists, the type is
    fixed / floating / planar) and moveit_core's RobotModel::constructJointModel, which uses a
    virtual joint only when its child link is the URDF's root link ("Skipping virtual joint ...
    does not match the URDF frame") and then takes its parent frame as the model frame."""
    _, pkg = design
    urdf = ET.parse(pkg / f"config/{ROBOT}.urdf").getroot()
    srdf = ET.parse(pkg / f"config/{ROBOT}.srdf").getroot()
    links = {e.get("name") for e in urdf.findall("link")}
    [vj] = srdf.findall("virtual_joint")
    assert vj.get("type") == "fixed" and vj.get("parent_frame") == "world"
    assert vj.get("child_link") == _root_link(urdf) == f"{PREFIX}world"
    mount = next(j for j in urdf.findall("joint") if j.find("parent").get("link") == vj.get("child_link"))
    assert mount.find("child").get("link") == f"{PREFIX}base_link"  # world -> (fixed, base pose) -> base
    groups = {g.get("name"): g for g in srdf.findall("group")}
    [eef] = srdf.findall("end_effector")
    assert eef.get("group") in groups and eef.get("parent_group") in groups and eef.get("parent_link") in links
    chain = groups[eef.get("parent_group")].find("chain")
    arm_links = set()
    link = chain.get("tip_link")
    parent = {j.find("child").get("link"): j.find("parent").get("link") for j in urdf.findall("joint")}
    while link != chain.get("base_link"):
        arm_links.add(link)
        link = parent[link]
    assert eef.get("parent_link") in arm_links | {chain.get("base_link")}  # RobotModel: in its parent group
    assert {e.get("name") for e in groups[eef.get("group")].findall("link")} <= links
    # the element order of the Setup Assistant's srdf (SA/moveit_setup_framework/src/srdf_config.cpp)
    order = [c.tag for c in srdf]
    assert order.index("end_effector") > max(i for i, t in enumerate(order) if t in ("group", "group_state"))
    assert order.index("virtual_joint") < order.index("disable_collisions")


def test_every_link_and_joint_name_carries_the_prefix(design) -> None:
    """--prefix alone: the design's name ("moveit export") as a ROS name; every file that names a
    joint or link agrees (URDF, SRDF, paths.json, trajectories, the viewer's data, the package)."""
    out, pkg = design
    urdf = ET.parse(out / "robot.urdf").getroot()
    names = [e.get("name") for kind in ("link", "joint") for e in urdf.iter(kind)]
    assert names and all(n.startswith(PREFIX) for n in names), names
    assert len(set(names)) == len(names)
    srdf = ET.parse(out / "robot.srdf").getroot()
    srdf_names = [e.get(a) for e in srdf.iter() for a in ("link1", "link2", "base_link", "tip_link", "child_link",
                                                          "parent_link") if e.get(a)]
    srdf_names += [j.get("name") for s in srdf.iter("group_state") for j in s.iter("joint")]
    assert srdf_names and all(n.startswith(PREFIX) for n in srdf_names), srdf_names
    actuated = [j.get("name") for j in urdf.findall("joint") if j.get("type") != "fixed"]
    assert actuated == [f"{PREFIX}joint_{i + 1}" for i in range(len(actuated))]
    for s in json.loads((out / "paths.json").read_text())["segments"]:
        assert s["joint_names"] == actuated
    assert json.loads((out / "spec.json").read_text())["name_prefix"] == "auto"
    viewer = (out / "viewer.html").read_text()
    assert json.dumps(actuated)[1:-1] in viewer.replace(", ", ",").replace(",", ", ")
    assert (pkg / f"config/{ROBOT}.urdf").read_text().count(f'<joint name="{PREFIX}joint_') == 2 * len(actuated)


def test_a_bad_prefix_is_refused_naming_the_field(tmp_path: Path) -> None:
    spec = tmp_path / "spec.json"
    spec.write_text(json.dumps(SPEC))
    r = subprocess.run([sys.executable, "-m", "modsynth.worker.cli", "design", str(spec), "--out", str(tmp_path / "o"),
                        "--prefix", "2-arms"], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "name_prefix" in r.stderr and not (tmp_path / "o").exists(), r.stderr
    from modsynth.engine.export.names import check_unique, prefix_artifacts, resolve_prefix
    assert resolve_prefix("auto", "Paper case: 3 TSLs") == "paper_case_3_tsls_"
    assert resolve_prefix("auto", "3 arms") == "arm_3_arms_" and resolve_prefix(None, "x") == ""
    twice = '<robot name="r"><link name="world"/><link name="a"/><link name="a"/></robot>'
    with pytest.raises(ValueError, match=r"name_prefix: the link names \['a'\] are not unique"):
        check_unique(twice)
    assert prefix_artifacts({"bom.csv": "x"}, "p_") == {"bom.csv": "x"}


def test_demo_launch_publishes_the_scene(design) -> None:
    """demo.launch.py adds MoveIt's moveit_publish_scene_from_text (moveit_ros_planning,
    planning_components_tools/src/publish_scene_from_text.cpp: ``--scene FILE`` publishes the
    file as a PlanningScene diff; it reads the model from its robot_description parameters)
    with the package's installed config/<robot>.scene."""
    _, pkg = design
    tree = ast.parse((pkg / "launch/demo.launch.py").read_text())
    calls = [c for c in ast.walk(tree) if isinstance(c, ast.Call)]
    [node] = [c for c in calls if isinstance(c.func, ast.Name) and c.func.id == "Node"]
    kw = {k.arg: k.value for k in node.keywords}
    assert ast.literal_eval(kw["package"]) == "moveit_ros_planning"
    assert ast.literal_eval(kw["executable"]) == "moveit_publish_scene_from_text"
    args = kw["arguments"]
    assert ast.literal_eval(args.elts[0]) == "--scene" and isinstance(args.elts[1], ast.Name)
    params = {ast.unparse(p) for p in kw["parameters"].elts}
    assert params == {"config.robot_description", "config.robot_description_semantic"}
    [join] = [c for c in calls if ast.unparse(c.func) == "os.path.join"]
    share = join.args[0]
    assert ast.unparse(share.func) == "get_package_share_directory" and ast.literal_eval(share.args[0]) == pkg.name
    rel = Path(*(ast.literal_eval(a) for a in join.args[1:]))
    assert (pkg / rel).is_file() and rel.suffix == ".scene"
    assert "install(DIRECTORY launch config DESTINATION share/${PROJECT_NAME})" in (pkg / "CMakeLists.txt").read_text()
    assert any(ast.unparse(c.func).endswith("add_action") for c in calls)  # added to moveit's demo launch


def test_plan_and_ik_read_the_prefixed_arm(design, tmp_path: Path) -> None:
    """`modsynth plan` of the prefixed design writes prefixed joint names too, and `modsynth ik`
    finds the prefixed root and tool links by default."""
    out, _ = design
    shutil.copytree(out, tmp_path / "out")
    targets = tmp_path / "targets.json"
    targets.write_text(json.dumps(SPEC["task_locations"]))
    r = subprocess.run([sys.executable, "-m", "modsynth.worker.cli", "plan", str(tmp_path / "out"), "--targets", str(targets),
                        "--quiet"], cwd=ROOT, capture_output=True, text=True, timeout=DESIGN_RUN_S)
    assert r.returncode == 0, r.stderr
    urdf = ET.parse(out / "robot.urdf").getroot()
    actuated = [j.get("name") for j in urdf.findall("joint") if j.get("type") != "fixed"]
    for s in json.loads((tmp_path / "out" / "plan" / "paths.json").read_text())["segments"]:
        assert s["joint_names"] == actuated
    ik = subprocess.run([sys.executable, "-m", "modsynth.worker.cli", "ik", str(out / "robot.urdf"), "--position",
                         *map(str, SPEC["task_locations"][0]["position"])], cwd=ROOT, capture_output=True, text=True,
                        timeout=120)
    assert ik.returncode == 0, ik.stderr
    assert json.loads(ik.stdout)["joint_names"] == actuated
