"""A MoveIt 2 configuration package of a designed arm, shaped like the Setup Assistant's.

Made from what a design stores (the spec's JSON, ``robot.urdf``, ``robot.srdf``), so a
package can be built for any finished design.  Layout (``<robot>`` is the URDF's robot
name, the package ``<robot>_moveit_config``):

- ``package.xml`` (format 3), ``CMakeLists.txt`` (ament_cmake; installs launch/, config/
  and .setup_assistant), ``.setup_assistant`` (urdf / srdf paths, package settings and
  the control interfaces, which ``MoveItConfigsBuilder`` reads);
- ``config/<robot>.urdf``: ``robot.urdf`` plus a ``<ros2_control>`` block
  (``mock_components/GenericSystem``; per joint a ``position`` command interface and
  ``position`` / ``velocity`` state interfaces, the position's ``initial_value`` the
  first TSL's joint value); ``config/<robot>.srdf``: ``robot.srdf``;
- ``config/kinematics.yaml``: KDL (``kdl_kinematics_plugin/KDLKinematicsPlugin``, part
  of moveit_kinematics), position-only IK when the arm has fewer than 6 joints;
  TRAC-IK (``trac_ik_kinematics_plugin/TRAC_IKKinematicsPlugin``, package
  ``trac_ik_kinematics_plugin``) is the documented alternative, in a comment;
- ``config/joint_limits.yaml``: per joint the URDF's velocity limit (the actuator's
  no-load speed) and the spec's ``planning.acceleration_limit``;
- ``config/ompl_planning.yaml`` (the spec's planner is the group's default),
  ``moveit_controllers.yaml`` and ``ros2_controllers.yaml`` (one
  JointTrajectoryController ``arm_controller`` and the joint-state broadcaster),
  ``initial_positions.yaml``, ``pilz_cartesian_limits.yaml``;
- ``config/<robot>.scene``: the obstacles (:mod:`engine.export.moveit_scene`);
- ``config/trajectories.json`` (when the design's ``paths.json`` is given): the design's
  motion, every planned move and every followed process path (``kind`` "plan" or
  "follow"), as ``trajectory_msgs/JointTrajectory``-shaped segments
  (:mod:`engine.export.trajectories`), for the ``arm_controller``'s
  ``follow_joint_trajectory`` action;
- ``launch/``: ``demo`` (which also publishes ``config/<robot>.scene`` to the planning scene), ``move_group``, ``rsp``, ``moveit_rviz``, ``spawn_controllers``,
  ``static_virtual_joint_tfs``, ``warehouse_db`` and ``setup_assistant`` ``.launch.py``,
  each calling ``moveit_configs_utils.launches.generate_<name>_launch``.

No ``moveit.rviz`` is written (RViz starts with its default layout).
"""
from __future__ import annotations

import io
import time
import xml.etree.ElementTree as ET
import zipfile
from typing import Any, Mapping, Optional

import yaml

from modsynth.engine.export.moveit_scene import scene_text
from modsynth.engine.export.trajectories import trajectories_json

GROUP, CONTROLLER = "arm", "arm_controller"
LAUNCHES = ("demo", "move_group", "rsp", "moveit_rviz", "spawn_controllers", "static_virtual_joint_tfs",
            "warehouse_db", "setup_assistant")
KDL = "kdl_kinematics_plugin/KDLKinematicsPlugin"
TRAC_IK = "trac_ik_kinematics_plugin/TRAC_IKKinematicsPlugin"
_PLANNER_TYPES = {"RRTConnect": "geometric::RRTConnect", "RRT": "geometric::RRT", "RRTstar": "geometric::RRTstar",
                  "PRM": "geometric::PRM", "PRMstar": "geometric::PRMstar", "BITstar": "geometric::BITstar",
                  "KPIECE1": "geometric::KPIECE", "BKPIECE1": "geometric::BKPIECE"}
EXEC_DEPENDS = ("moveit_ros_move_group", "moveit_kinematics", "moveit_planners", "moveit_simple_controller_manager",
                "moveit_configs_utils", "moveit_ros_visualization", "moveit_ros_warehouse", "moveit_setup_assistant",
                "robot_state_publisher", "joint_state_publisher", "joint_state_publisher_gui", "tf2_ros", "xacro",
                "rviz2", "controller_manager", "joint_state_broadcaster", "joint_trajectory_controller",
                "warehouse_ros_mongo")


def arm_joints(urdf: str) -> tuple[str, list[dict[str, Any]]]:
    """(robot name, [{name, type, velocity [rad/s], lower, upper}] of the moving joints in
    document order) of a URDF text."""
    root = ET.fromstring(urdf)
    joints = []
    for j in root.iter("joint"):
        if j.get("type") in ("revolute", "continuous", "prismatic"):
            lim = j.find("limit")
            joints.append({"name": j.get("name"), "type": j.get("type"),
                           "velocity": float(lim.get("velocity")),
                           "lower": lim.get("lower"), "upper": lim.get("upper")})
    return root.get("name"), joints


def first_state(srdf: str, names: list[str]) -> dict[str, float]:
    """The joint values of the SRDF's first group state (``tsl_0``), zeros without one."""
    state = ET.fromstring(srdf).find("group_state")
    values = {} if state is None else {j.get("name"): float(j.get("value")) for j in state.iter("joint")}
    return {n: values.get(n, 0.0) for n in names}


def urdf_with_ros2_control(urdf: str, initial: Mapping[str, float]) -> str:
    """``urdf`` with a ``<ros2_control>`` block (mock hardware) before ``</robot>``: one
    ``<joint>`` per entry of ``initial`` (joint name -> initial position [rad])."""
    block = ['  <ros2_control name="FakeSystem" type="system">', "    <hardware>",
             "      <!-- simulated: replace with the real actuators' hardware interface -->",
             "      <plugin>mock_components/GenericSystem</plugin>", "    </hardware>"]
    for name, q in initial.items():
        block += [f'    <joint name="{name}">', '      <command_interface name="position"/>',
                  '      <state_interface name="position">',
                  f'        <param name="initial_value">{float(q)!r}</param>', "      </state_interface>",
                  '      <state_interface name="velocity"/>', "    </joint>"]
    block.append("  </ros2_control>")
    head, sep, tail = urdf.rpartition("</robot>")
    if not sep:
        raise ValueError("robot.urdf has no </robot>")
    return head + "\n".join(block) + "\n" + sep + tail


def _yaml(comment: str, doc: Any) -> str:
    head = "".join(f"# {line}\n" if line else "#\n" for line in comment.splitlines())
    return head + yaml.safe_dump(doc, sort_keys=False, default_flow_style=False)


def _kinematics(n: int) -> str:
    group: dict[str, Any] = {"kinematics_solver": KDL, "kinematics_solver_search_resolution": 0.005,
                             "kinematics_solver_timeout": 0.05}
    if n < 6:  # a full pose is out of reach in general; KDL otherwise fails on the orientation
        group["position_only_ik"] = True
    return _yaml(f"IK of group '{GROUP}': KDL, installed with moveit_kinematics.\n"
                 "TRAC-IK instead (apt install ros-$ROS_DISTRO-trac-ik-kinematics-plugin):\n"
                 f"  kinematics_solver: {TRAC_IK}\n  solve_type: Distance", {GROUP: group})


def _joint_limits(joints: list[dict[str, Any]], accel: float) -> str:
    limits = {j["name"]: {"has_velocity_limits": True, "max_velocity": j["velocity"],
                          "has_acceleration_limits": True, "max_acceleration": float(accel)} for j in joints}
    return _yaml("Velocity: the actuator's no-load speed (as in the URDF) [rad/s]; acceleration: the\n"
                 "spec's planning.acceleration_limit [rad/s^2], the limits modsynth's paths are timed with.\n"
                 "Requests are scaled by the factors below (raise them to 1.0 for full speed).",
                 {"default_velocity_scaling_factor": 0.1, "default_acceleration_scaling_factor": 0.1,
                  "joint_limits": limits})


def _ompl(names: list[str], planner: str) -> str:
    # keyed by the OMPL class name, as moveit_configs_utils' ompl_defaults.yaml
    configs = {t.split("::")[1]: {"type": t} for t in _PLANNER_TYPES.values()}
    first = _PLANNER_TYPES[planner].split("::")[1]
    order = [first] + [k for k in configs if k != first]
    return _yaml("OMPL pipeline; the spec's planner is the group's default.", {
        "planning_plugins": ["ompl_interface/OMPLPlanner"],
        "request_adapters": ["default_planning_request_adapters/ResolveConstraintFrames",
                             "default_planning_request_adapters/ValidateWorkspaceBounds",
                             "default_planning_request_adapters/CheckStartStateBounds",
                             "default_planning_request_adapters/CheckStartStateCollision"],
        "response_adapters": ["default_planning_response_adapters/AddTimeOptimalParameterization",
                              "default_planning_response_adapters/ValidateSolution",
                              "default_planning_response_adapters/DisplayMotionPath"],
        "planner_configs": configs,
        GROUP: {"default_planner_config": order[0], "planner_configs": order,
                "projection_evaluator": f"joints({','.join(names[:2])})",
                "longest_valid_segment_fraction": 0.005}})


def _controllers(names: list[str]) -> tuple[str, str]:
    moveit = {"moveit_controller_manager": "moveit_simple_controller_manager/MoveItSimpleControllerManager",
              "moveit_simple_controller_manager": {
                  "controller_names": [CONTROLLER],
                  CONTROLLER: {"type": "FollowJointTrajectory", "joints": names,
                               "action_ns": "follow_joint_trajectory", "default": True}}}
    ros2 = {"controller_manager": {"ros__parameters": {
                "update_rate": 100,
                CONTROLLER: {"type": "joint_trajectory_controller/JointTrajectoryController"},
                "joint_state_broadcaster": {"type": "joint_state_broadcaster/JointStateBroadcaster"}}},
            CONTROLLER: {"ros__parameters": {"joints": names, "command_interfaces": ["position"],
                                             "state_interfaces": ["position", "velocity"],
                                             "allow_nonzero_velocity_at_trajectory_end": True}}}
    return (_yaml("MoveIt's controller manager: executes on the ros2_control controller below.", moveit),
            _yaml("ros2_control: update rate [Hz], the controllers and their joints.", ros2))


def _pilz(joints: list[dict[str, Any]], reach: float) -> str:
    w = min(j["velocity"] for j in joints)  # the slowest joint bounds a sure tool rotation rate
    return _yaml("Pilz industrial motion planner: Cartesian limits, estimated from the slowest joint's\n"
                 f"speed [rad/s] and the arm's reach ({reach:.3f} m); tune for the job.",
                 {"cartesian_limits": {"max_trans_vel": round(w * reach, 4), "max_trans_acc": round(2 * w * reach, 4),
                                       "max_trans_dec": -round(2 * w * reach, 4), "max_rot_vel": round(w, 4)}})


def _reach(urdf: str) -> float:
    """Sum of the joint-to-joint offsets along the chain [m] (an upper bound of the reach);
    the base mount (the joint from the root link, ``world`` or ``<prefix>world``) is not
    part of the arm."""
    total = 0.0
    root = ET.fromstring(urdf)
    children = {j.find("child").get("link") for j in root.findall("joint")}
    roots = {link.get("name") for link in root.iter("link")} - children
    for j in root.iter("joint"):
        o = j.find("origin")
        if j.find("parent").get("link") not in roots and o is not None:
            total += sum(float(v) ** 2 for v in o.get("xyz", "0 0 0").split()) ** 0.5
    return total


def _package_xml(pkg: str, robot: str) -> str:
    deps = "\n".join(f"  <exec_depend>{d}</exec_depend>" for d in EXEC_DEPENDS)
    return f"""<?xml version="1.0"?>
<package format="3">
  <name>{pkg}</name>
  <version>0.1.0</version>
  <description>MoveIt 2 configuration of the modular arm {robot}, exported by modsynth</description>
  <maintainer email="user@example.com">modsynth user</maintainer>
  <license>BSD-3-Clause</license>
  <buildtool_depend>ament_cmake</buildtool_depend>
{deps}
  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
"""


def _cmake(pkg: str) -> str:
    return (f"cmake_minimum_required(VERSION 3.22)\nproject({pkg})\n\nfind_package(ament_cmake REQUIRED)\n"
            "ament_package()\n\n# the launch files, the configuration and the Setup Assistant's file\n"
            "install(DIRECTORY launch config DESTINATION share/${PROJECT_NAME})\n"
            "install(FILES .setup_assistant DESTINATION share/${PROJECT_NAME})\n")


def _demo_launch(robot: str, pkg: str) -> str:
    """``demo.launch.py``: moveit_configs_utils' demo, then the obstacles of ``config/<robot>.scene``
    published to move_group's planning scene by MoveIt's ``moveit_publish_scene_from_text``
    (moveit_ros_planning; ``--scene FILE`` publishes a PlanningScene diff, and it reads the
    robot model from its ``robot_description`` parameters)."""
    return (f'"""demo: generated by modsynth for {robot} (moveit_configs_utils), with the task\'s obstacles."""\n'
            "import os\n\n"
            "from ament_index_python.packages import get_package_share_directory\n"
            "from launch_ros.actions import Node\n"
            "from moveit_configs_utils import MoveItConfigsBuilder\n"
            "from moveit_configs_utils.launches import generate_demo_launch\n\n\n"
            "def generate_launch_description():\n"
            f'    config = MoveItConfigsBuilder("{robot}", package_name="{pkg}").to_moveit_configs()\n'
            "    launch = generate_demo_launch(config)\n"
            f'    scene = os.path.join(get_package_share_directory("{pkg}"), "config", "{robot}.scene")\n'
            '    launch.add_action(Node(package="moveit_ros_planning", executable="moveit_publish_scene_from_text",\n'
            '                           arguments=["--scene", scene], output="screen",\n'
            "                           parameters=[config.robot_description, config.robot_description_semantic]))\n"
            "    return launch\n")


def _launch(name: str, robot: str, pkg: str) -> str:
    if name == "demo":
        return _demo_launch(robot, pkg)
    return (f'"""{name}: generated by modsynth for {robot} (moveit_configs_utils)."""\n'
            "from moveit_configs_utils import MoveItConfigsBuilder\n"
            f"from moveit_configs_utils.launches import generate_{name}_launch\n\n\n"
            "def generate_launch_description():\n"
            f'    config = MoveItConfigsBuilder("{robot}", package_name="{pkg}").to_moveit_configs()\n'
            f"    return generate_{name}_launch(config)\n")


def package_files(spec: Mapping[str, Any], urdf: str, srdf: str, timestamp: Optional[float] = None,
                  paths_json: Optional[str] = None) -> tuple[str, dict[str, str]]:
    """(package name, {path in the package: text}) of a design.

    spec : the task spec as JSON (``planning`` and ``obstacles`` are used); urdf, srdf :
    ``robot.urdf`` and ``robot.srdf``; timestamp [s since the epoch] for
    ``.setup_assistant`` (default now); paths_json : the design's ``paths.json`` text, whose
    planned and followed segments go to ``config/trajectories.json`` (None: no such file).
    """
    robot, joints = arm_joints(urdf)
    names = [j["name"] for j in joints]
    pkg = f"{robot}_moveit_config"
    planning = spec.get("planning") or {}
    initial = first_state(srdf, names)
    moveit_ctl, ros2_ctl = _controllers(names)
    setup = {"moveit_setup_assistant_config": {
        "urdf": {"package": pkg, "relative_path": f"config/{robot}.urdf"},
        "srdf": {"relative_path": f"config/{robot}.srdf"},
        "package_settings": {"author_name": "modsynth user", "author_email": "user@example.com",
                             "generated_timestamp": int(time.time() if timestamp is None else timestamp)},
        "control_xacro": {"command": ["position"], "state": ["position", "velocity"]}}}
    files = {
        "package.xml": _package_xml(pkg, robot),
        "CMakeLists.txt": _cmake(pkg),
        ".setup_assistant": _yaml("Written by modsynth in the MoveIt Setup Assistant's layout.", setup),
        f"config/{robot}.urdf": urdf_with_ros2_control(urdf, initial),
        f"config/{robot}.srdf": srdf,
        "config/kinematics.yaml": _kinematics(len(names)),
        "config/joint_limits.yaml": _joint_limits(joints, planning.get("acceleration_limit", 2.0)),
        "config/ompl_planning.yaml": _ompl(names, planning.get("planner", "RRTConnect")),
        "config/moveit_controllers.yaml": moveit_ctl,
        "config/ros2_controllers.yaml": ros2_ctl,
        "config/initial_positions.yaml": _yaml("Initial joint values of the mock hardware [rad]: the first TSL's.",
                                               {"initial_positions": initial}),
        "config/pilz_cartesian_limits.yaml": _pilz(joints, _reach(urdf)),
        f"config/{robot}.scene": scene_text(robot, spec.get("obstacles") or []),
    }
    if paths_json is not None:
        files["config/trajectories.json"] = trajectories_json(paths_json)
    files.update({f"launch/{n}.launch.py": _launch(n, robot, pkg) for n in LAUNCHES})
    return pkg, files


def package_zip(spec: Mapping[str, Any], urdf: str, srdf: str, timestamp: Optional[float] = None,
                paths_json: Optional[str] = None) -> bytes:
    """The package as a ZIP, its files under ``<package name>/`` (see :func:`package_files`)."""
    pkg, files = package_files(spec, urdf, srdf, timestamp, paths_json)
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        for path, text in files.items():
            z.writestr(f"{pkg}/{path}", text)
    return buf.getvalue()
