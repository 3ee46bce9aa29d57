"""URDF of a modular composition.

Tree (all frames are the DH frames of :mod:`engine.synthesis.kinematics`):

    world --fixed(base pose)--> base_link --joint_1--> link_1 --joint_2--> ... link_n
          --tool_joint(fixed, Tz(d_n) Tx(a_n) Rx(alpha_n))--> tool --fixed--> payload

``joint_i`` turns about its local z, with origin Tz(d_{i-1}) Tx(a_{i-1}) Rx(alpha_{i-1})
in link_{i-1} (identity for joint_1), so link_i's frame is
F_{i-1} Rz(theta_i) and the ``tool`` frame is the DH tool frame F_n.  Limits: position
from ``spec.bounds.theta``, velocity = the actuator's no-load speed [rad/s], effort = its
maximum torque [N m].  A joint whose ``bounds.theta`` spans a whole turn is
``continuous`` (the actuators have no end stops; planning may cross +-pi), else
``revolute`` with those position limits.  Each link's inertial is the combined mass, COM and inertia of its
parts (:mod:`engine.modules.mass_model`); each part with a shape gets a visual and a collision
element (cylinders for joint-module parts, boxes of the link model's section for link
modules).  ``payload`` exists only when ``payload_kg > 0``.
"""
from __future__ import annotations

from xml.sax.saxutils import quoteattr

import numpy as np

from modsynth.engine.modules.catalog import Catalog
from modsynth.engine.synthesis.kinematics import is_full_turn, rpy_from_matrix
from modsynth.engine.motion.timing import rpm_to_rad_s
from modsynth.engine.modules.mass_model import Body, Part, drawn_parts, joint_origin

_COLORS = {"H": "0.25 0.25 0.28 1", "L": "0.35 0.55 0.8 1", "link": "0.8 0.8 0.82 1"}


def _f(x: float) -> str:
    return repr(float(x)) if x != 0 else "0"


def _origin(T: np.ndarray) -> str:
    xyz = " ".join(_f(v) for v in T[:3, 3])
    rpy = " ".join(_f(v) for v in rpy_from_matrix(T[:3, :3]))
    return f'<origin xyz="{xyz}" rpy="{rpy}"/>'


def _geometry(part: Part) -> str:
    kind, dims = part.shape
    if kind == "cylinder":
        return f'<geometry><cylinder radius="{_f(dims[0])}" length="{_f(dims[1])}"/></geometry>'
    return f'<geometry><box size="{" ".join(_f(s) for s in dims)}"/></geometry>'


def _link_xml(body: Body) -> list[str]:
    out = [f"  <link name={quoteattr(body.name)}>"]
    if body.mass > 0:
        c, I = body.com, body.inertia
        out += ["    <inertial>",
                f'      <origin xyz="{" ".join(_f(v) for v in c)}" rpy="0 0 0"/>',
                f'      <mass value="{_f(body.mass)}"/>',
                f'      <inertia ixx="{_f(I[0, 0])}" ixy="{_f(I[0, 1])}" ixz="{_f(I[0, 2])}" '
                f'iyy="{_f(I[1, 1])}" iyz="{_f(I[1, 2])}" izz="{_f(I[2, 2])}"/>',
                "    </inertial>"]
    for k, p in enumerate(drawn_parts(body)):
        color = "link" if p.kind.endswith("_link") else p.variant
        name = quoteattr(f"{body.name}_{p.kind}_{k}")
        out += [f"    <visual name={name}>", f"      {_origin(p.pose)}", f"      {_geometry(p)}",
                f'      <material name="{color}"><color rgba="{_COLORS[color]}"/></material>',
                "    </visual>",
                f"    <collision name={name}>", f"      {_origin(p.pose)}", f"      {_geometry(p)}",
                "    </collision>"]
    out.append("  </link>")
    return out


def _fixed(name: str, parent: str, child: str, T: np.ndarray) -> list[str]:
    return [f'  <joint name="{name}" type="fixed">', f'    <parent link="{parent}"/>',
            f'    <child link="{child}"/>', f"    {_origin(T)}", "  </joint>"]


def _revolute(i: int, parent: str, child: str, T: np.ndarray, limits: tuple[float, float],
              act) -> list[str]:
    """A revolute joint, or a continuous one when ``limits`` span a whole turn (the
    actuators turn without end stops, and the planner may then cross +-pi)."""
    vel = rpm_to_rad_s(act.no_load_speed_rpm)
    cont = bool(is_full_turn(*limits))
    bounds = "" if cont else f'lower="{_f(limits[0])}" upper="{_f(limits[1])}" '
    return [f'  <joint name="joint_{i}" type="{"continuous" if cont else "revolute"}">',
            f'    <parent link="{parent}"/>',
            f'    <child link="{child}"/>', f"    {_origin(T)}", '    <axis xyz="0 0 1"/>',
            f'    <limit {bounds}effort="{_f(act.max_torque_nm)}" velocity="{_f(vel)}"/>',
            "  </joint>"]


def urdf_xml(name: str, dh: np.ndarray, variants: str, bodies: list[Body], cat: Catalog,
             base: np.ndarray, theta_limits: tuple[float, float]) -> str:
    """The URDF document of the composition.

    dh : (n, 3) as-built DH table; variants : e.g. "HLL"; bodies : from
    :func:`engine.modules.mass_model.build_bodies`; base : (4, 4) base pose;
    theta_limits : (lower, upper) [rad] for every joint.
    """
    dh = np.asarray(dh, dtype=float)
    n = dh.shape[0]
    by_name = {b.name: b for b in bodies}
    lines = ['<?xml version="1.0"?>', f"<robot name={quoteattr(name)}>", '  <link name="world"/>']
    lines += _fixed("base_mount", "world", "base_link", base)
    lines += _link_xml(by_name["base_link"])
    parent = "base_link"
    for i in range(1, n + 1):
        T = np.eye(4) if i == 1 else joint_origin(dh[i - 2])
        lines += _revolute(i, parent, f"link_{i}", T, theta_limits, cat.actuators[variants[i - 1]])
        lines += _link_xml(by_name[f"link_{i}"])
        parent = f"link_{i}"
    lines += _fixed("tool_joint", parent, "tool", joint_origin(dh[n - 1]))
    lines += _link_xml(by_name["tool"])
    if by_name["payload"].mass > 0:
        lines += _fixed("payload_joint", "tool", "payload", np.eye(4))
        lines += _link_xml(by_name["payload"])
    lines.append("</robot>")
    return "\n".join(lines) + "\n"
