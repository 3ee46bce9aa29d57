"""SRDF of a modular composition, for MoveIt: the planning group, one named state per TSL
and the allowed-collision pairs of the URDF's collision geometry.

- group ``arm``: the chain ``base_link`` -> ``tool``; group ``tool``: the links ``tool``
  (and ``payload``), the end effector ``tool`` (parent link ``tool``, parent group ``arm``);
- group states ``tsl_0`` .. ``tsl_{N-1}``: the as-built joint values at the TSLs (with process
  paths, ``tsl_k`` for the user's TSL k and ``path_p_pose_i`` for a path's sample);
- the virtual joint ``virtual_joint``: fixed, from the frame ``world`` to the URDF's root link
  (MoveIt attaches it only to the root; the URDF's root is ``world``, or ``<prefix>world``
  with a name prefix, :mod:`engine.export.names`; the base pose is the URDF's ``base_mount``);
- ``disable_collisions``, in the manner of MoveIt's Setup Assistant: "Adjacent" for a
  link and its nearest ancestor with geometry (their modules bolt together, so they
  touch), and, from
  ``samples`` random configurations in the joint limits (seeded), "Never" for a pair that
  never collided and "Always" for one that always did.  Every other pair stays checked
  (the Assistant's "Default", pairs in contact at the zero configuration, is not used:
  such pairs stay checked, which is stricter).

The collision geometry is the URDF's (:func:`engine.modules.mass_model.drawn_parts`: joint-module
cylinders and link-module boxes); links without geometry (``world``, ``payload``) have no
pairs.  "Never" is a sampled claim, as in MoveIt.
"""
from __future__ import annotations

from itertools import combinations
from typing import Optional, Sequence
from xml.sax.saxutils import quoteattr

import fcl
import numpy as np

from modsynth.engine.synthesis.collision import shape_geometry
from modsynth.engine.modules.mass_model import Body, body_poses, drawn_parts


def _objects(body: Body) -> list[tuple[fcl.CollisionObject, np.ndarray]]:
    """(FCL object, part pose (4, 4) in the body frame) per collision element of ``body``."""
    out = []
    for part in drawn_parts(body):
        out.append((fcl.CollisionObject(shape_geometry(part.shape), fcl.Transform()), part.pose))
    return out


def collision_pairs(bodies: list[Body], dh: np.ndarray, base: np.ndarray, lower: np.ndarray,
                    upper: np.ndarray, samples: int = 1000, seed: int = 0) -> dict[tuple[str, str], str]:
    """Pairs of link names to exclude from self-collision checks, with MoveIt's reason.

    bodies : :func:`engine.modules.mass_model.build_bodies` order (base_link, link_1..link_n,
    tool, payload); dh : (n, 3); base : (4, 4); lower, upper : (n,) joint limits [rad].
    Returns {(link_a, link_b): "Adjacent" | "Never" | "Always"}, a before b in body order.
    """
    names = [b.name for b in bodies]
    parent = {"link_1": "base_link", "tool": f"link_{len(dh)}", "payload": "tool"}
    parent.update({f"link_{i + 1}": f"link_{i}" for i in range(1, len(dh))})
    objs = [_objects(b) for b in bodies]
    shaped = [k for k, o in enumerate(objs) if o]
    pairs = list(combinations(shaped, 2))
    out: dict[tuple[str, str], str] = {}
    has_geometry = {names[k] for k in shaped}
    for j in shaped:  # the nearest ancestor with geometry (MoveIt skips links without any)
        p = parent.get(names[j])
        while p is not None and p not in has_geometry:
            p = parent.get(p)
        if p is not None:
            out[(p, names[j])] = "Adjacent"
    todo = [(i, j) for i, j in pairs if (names[i], names[j]) not in out]
    hits = dict.fromkeys(todo, 0)
    theta = np.random.default_rng(seed).uniform(lower, upper, (samples, len(dh)))
    request = fcl.CollisionRequest()
    for P in body_poses(dh, theta, base):
        for k in shaped:
            for obj, pose in objs[k]:
                T = P[k] @ pose
                obj.setTransform(fcl.Transform(T[:3, :3], T[:3, 3]))
        for i, j in todo:
            if any(fcl.collide(a, b, request, fcl.CollisionResult()) for a, _ in objs[i] for b, _ in objs[j]):
                hits[(i, j)] += 1
    for (i, j), h in hits.items():
        if h == 0:
            out[(names[i], names[j])] = "Never"
        elif h == samples:
            out[(names[i], names[j])] = "Always"
    return out


def srdf_xml(robot_name: str, joint_names: list[str], tsl_joint_values: np.ndarray,
             pairs: dict[tuple[str, str], str], payload: bool = False,
             state_names: Optional[Sequence[str]] = None) -> str:
    """The SRDF text.  tsl_joint_values : (N, n) [rad]; pairs : :func:`collision_pairs`;
    payload : the URDF has a ``payload`` link (it joins the end-effector group); state_names :
    the group state of each row (default ``tsl_k``; a process path's samples are ``path_p_pose_i``)."""
    lines = ['<?xml version="1.0"?>', f"<robot name={quoteattr(robot_name)}>",
             '  <group name="arm">', '    <chain base_link="base_link" tip_link="tool"/>', "  </group>",
             '  <group name="tool">', '    <link name="tool"/>', *(['    <link name="payload"/>'] if payload else []),
             "  </group>"]
    for k, q in enumerate(np.atleast_2d(tsl_joint_values)):
        name = state_names[k] if state_names is not None else f"tsl_{k}"
        lines.append(f'  <group_state name={quoteattr(name)} group="arm">')
        lines += [f'    <joint name={quoteattr(j)} value="{float(v)!r}"/>' for j, v in zip(joint_names, q)]
        lines.append("  </group_state>")
    lines += ['  <end_effector name="tool" parent_link="tool" group="tool" parent_group="arm"/>',
              '  <virtual_joint name="virtual_joint" type="fixed" parent_frame="world" child_link="world"/>']
    lines += [f"  <disable_collisions link1={quoteattr(a)} link2={quoteattr(b)} reason={quoteattr(r)}/>"
              for (a, b), r in pairs.items()]
    lines.append("</robot>")
    return "\n".join(lines) + "\n"


def checked_body_pairs(bodies: list[Body], disabled: dict[tuple[str, str], str]) -> list[tuple[int, int]]:
    """The body pairs (indices into ``bodies``) with geometry that ``disabled``
    (:func:`collision_pairs`) leaves enabled: MoveIt's self-collision pairs."""
    shaped = [k for k, b in enumerate(bodies) if drawn_parts(b)]
    return [(i, j) for i, j in combinations(shaped, 2) if (bodies[i].name, bodies[j].name) not in disabled]
