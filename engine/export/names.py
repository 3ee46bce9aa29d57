"""Joint and link names with a prefix, so that two designed arms can share one ROS scene.

The engine names an arm's links ``world``, ``base_link``, ``link_1`` .. ``link_n``, ``tool``,
``payload`` and its joints ``base_mount``, ``joint_1`` .. ``joint_n``, ``tool_joint``,
``payload_joint``.  A spec's ``name_prefix`` (``"auto"``: from the design's name,
:func:`resolve_prefix`) puts a prefix before every one of them in the files a design
writes: ``robot.urdf`` (links, joints, their parent/child links, visual and collision
names), ``robot.srdf`` (chain, group links, group-state joints, disabled pairs, the virtual
joint and its child link, the end effector's parent link) and ``paths.json``
(``joint_names``).  The viewer, the trajectories and the MoveIt package read the names from
these files, so they follow.  Group names (``arm``, ``tool``), state names (``tsl_k``), the
robot name and the virtual joint's parent frame ``world`` stay as they are: the URDF's root
becomes ``<prefix>world``, mounted on the shared ``world`` frame by the SRDF's virtual joint.
"""
from __future__ import annotations

import json
import re
import xml.etree.ElementTree as ET
from collections import Counter
from typing import Mapping, Optional

# tag -> the attributes of it that hold a link or joint name
URDF_NAMES = {"link": ("name",), "joint": ("name",), "parent": ("link",), "child": ("link",),
              "visual": ("name",), "collision": ("name",)}
SRDF_NAMES = {"chain": ("base_link", "tip_link"), "link": ("name",), "joint": ("name",),
              "disable_collisions": ("link1", "link2"), "virtual_joint": ("name", "child_link"),
              "end_effector": ("parent_link",)}
PREFIX_PATTERN = r"^[A-Za-z_][A-Za-z0-9_]*$"


def resolve_prefix(name_prefix: Optional[str], design_name: Optional[str]) -> str:
    """The prefix a spec asks for: ``""`` for none, the design's name as a ROS name plus
    ``_`` for ``"auto"`` (e.g. ``paper_case_3tsl_10_cubes_``), else ``name_prefix`` itself."""
    if not name_prefix:
        return ""
    if name_prefix != "auto":
        return name_prefix
    slug = re.sub(r"[^a-z0-9]+", "_", (design_name or "arm").lower()).strip("_") or "arm"
    return (slug if slug[0].isalpha() else f"arm_{slug}") + "_"


def _rename(text: str, attrs: Mapping[str, tuple[str, ...]], prefix: str) -> str:
    def tag(m: re.Match) -> str:
        out = m.group(0)
        for a in attrs.get(m.group(1), ()):
            out = re.sub(rf'(\s{a}=)"([^"]*)"', lambda q: f'{q.group(1)}"{prefix}{q.group(2)}"', out)
        return out
    return re.sub(r"<(\w+)\b[^>]*>", tag, text)


def check_unique(urdf: str) -> None:
    """ValueError naming every link or joint name the URDF holds twice, or a link named
    ``world`` below the root (the SRDF's virtual joint mounts the root on ``world``)."""
    root = ET.fromstring(urdf)
    for kind in ("link", "joint"):
        twice = sorted(n for n, c in Counter(e.get("name") for e in root.iter(kind)).items() if c > 1)
        if twice:
            raise ValueError(f"name_prefix: the {kind} names {twice} are not unique")
    children = {j.find("child").get("link") for j in root.findall("joint")}
    if "world" in children:
        raise ValueError("name_prefix: a link below the root is named 'world', the frame the arm is mounted on")


def prefix_artifacts(artifacts: Mapping[str, str], prefix: str) -> dict[str, str]:
    """``artifacts`` (file name -> text) with ``prefix`` before every link and joint name of
    ``robot.urdf``, ``robot.srdf`` and ``paths.json``; the other files unchanged.  With an
    empty prefix, ``artifacts`` as they are."""
    out = dict(artifacts)
    if not prefix:
        return out
    if "robot.urdf" in out:
        out["robot.urdf"] = _rename(out["robot.urdf"], URDF_NAMES, prefix)
        check_unique(out["robot.urdf"])
    if "robot.srdf" in out:
        out["robot.srdf"] = _rename(out["robot.srdf"], SRDF_NAMES, prefix)
    if "paths.json" in out:
        out["paths.json"] = prefix_paths(out["paths.json"], prefix)
    return out


def spec_artifacts(spec, artifacts: Mapping[str, str]) -> dict[str, str]:
    """:func:`prefix_artifacts` with the prefix ``spec`` (a TaskSpec) asks for."""
    return prefix_artifacts(artifacts, resolve_prefix(spec.name_prefix, spec.name))


def prefix_paths(paths_json: str, prefix: str) -> str:
    """``paths.json`` text with ``prefix`` before every segment's ``joint_names``."""
    if not prefix:
        return paths_json
    doc = json.loads(paths_json)
    for seg in doc.get("segments", []):
        seg["joint_names"] = [prefix + n for n in seg.get("joint_names", [])]
    return json.dumps(doc, indent=1)  # as engine.motion.task_motion writes it
