"""The spec's obstacles as a MoveIt planning-scene file (``.scene`` text format).

The format is what ``PlanningScene::loadGeometryFromStream`` reads (moveit/moveit2,
``moveit_core/planning_scene/src/planning_scene.cpp``; shapes by
``shapes::constructShapeFromText``, moveit/geometric_shapes ``src/shape_operations.cpp``),
in its "new" form (an object pose line with spaces):

    <scene name>
    * <object id>
    x y z                      object pose: translation [m]
    qx qy qz qw                and rotation (unit quaternion)
    <shape count>
    box | mesh | cylinder | sphere, then its numbers (below)
    x y z                      shape pose in the object frame
    qx qy qz qw
    r g b a                    colour (0 0 0 0: none)
    <subframe count>           (0)
    .

Shapes: ``box`` ``sx sy sz`` (centred), ``mesh`` ``V T`` then V lines ``x y z`` and T lines
``i j k``, ``cylinder`` ``radius length`` (axis z, centred), ``sphere`` ``radius``.
Each obstacle is one object at its ``position``/``rpy`` with one shape at the identity:
the spec's box is centred at its pose and a mesh's vertices are in its frame, as in
:mod:`engine.synthesis.collision`.  Poses are in the ``world`` frame, the URDF's root.
"""
from __future__ import annotations

import re
from typing import Any, Mapping, Sequence

import numpy as np

from modsynth.engine.synthesis.kinematics import pose_matrix


def _num(x: float) -> str:
    return repr(float(x))


def quaternion_xyzw(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (4,) as (x, y, z, w), w >= 0, of a rotation matrix R (3, 3)."""
    R = np.asarray(R, dtype=float)
    K = np.array([[R[0, 0] - R[1, 1] - R[2, 2], R[1, 0] + R[0, 1], R[2, 0] + R[0, 2], R[2, 1] - R[1, 2]],
                  [R[1, 0] + R[0, 1], R[1, 1] - R[0, 0] - R[2, 2], R[2, 1] + R[1, 2], R[0, 2] - R[2, 0]],
                  [R[2, 0] + R[0, 2], R[2, 1] + R[1, 2], R[2, 2] - R[0, 0] - R[1, 1], R[1, 0] - R[0, 1]],
                  [R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1], R[0, 0] + R[1, 1] + R[2, 2]]]) / 3.0
    w, v = np.linalg.eigh(K)  # Bar-Itzhack: the eigenvector of the largest eigenvalue; robust near 180 deg
    q = v[:, np.argmax(w)]
    return q if q[3] >= 0 else -q


def _pose_lines(T: np.ndarray) -> list[str]:
    return [" ".join(_num(v) for v in T[:3, 3]), " ".join(_num(v) for v in quaternion_xyzw(T[:3, :3]))]


def _shape_lines(ob: Mapping[str, Any]) -> list[str]:
    """The shape's lines in ``constructShapeFromText`` order."""
    kind = ob["type"]
    if kind == "box":
        return ["box", " ".join(_num(s) for s in ob["size"])]
    if kind == "mesh":
        lines = ["mesh", f"{len(ob['vertices'])} {len(ob['faces'])}"]
        lines += [" ".join(_num(c) for c in v) for v in ob["vertices"]]
        return lines + [" ".join(str(int(i)) for i in f) for f in ob["faces"]]
    if kind == "cylinder":
        return ["cylinder", f"{_num(ob['radius'])} {_num(ob['length'])}"]
    if kind == "sphere":
        return ["sphere", _num(ob["radius"])]
    raise ValueError(f"obstacle type {kind!r} has no .scene shape")


def object_ids(obstacles: Sequence[Mapping[str, Any]]) -> list[str]:
    """One id per obstacle: its name (whitespace made ``_``, since the parser trims the
    id line) or ``obstacle_<k>``; a repeated id gets ``_<k>`` appended (ids are unique)."""
    ids: list[str] = []
    for k, ob in enumerate(obstacles):
        base = re.sub(r"\s+", "_", (ob.get("name") or "").strip()) or f"obstacle_{k}"
        ids.append(base if base not in ids else f"{base}_{k}")
    return ids


def scene_text(name: str, obstacles: Sequence[Mapping[str, Any]]) -> str:
    """The ``.scene`` document of ``obstacles`` (the spec's JSON form) named ``name``."""
    lines = [name]
    for oid, ob in zip(object_ids(obstacles), obstacles):
        lines += [f"* {oid}", *_pose_lines(pose_matrix(ob.get("position", [0, 0, 0]), ob.get("rpy", [0, 0, 0]))),
                  "1", *_shape_lines(ob), *_pose_lines(np.eye(4)), "0 0 0 0", "0"]
    lines.append(".")
    return "\n".join(lines) + "\n"
