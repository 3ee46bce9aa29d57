"""Rigid bodies of a modular arm: where every module part sits and what it weighs.

One body per URDF link, in chain order:
  * ``base_link`` (frame = base pose) carries joint 1's actuator, input casing and
    twist unit (the part of a joint module fixed to its parent);
  * ``link_i`` (frame F_{i-1} Rz(theta_i), i = 1..n) carries joint i's output casing at
    its origin, the parallel link module(s) of d_i (boxes along z from the origin to
    (0, 0, d_i)), the perpendicular link module(s) of a_i (boxes along x from (0, 0, d_i)
    to (a_i, 0, d_i), rotated Rx(alpha_i)) and, for i < n, joint i+1's actuator, input casing and twist unit at
    the joint origin Tz(d_i) Tx(a_i) Rx(alpha_i);
  * ``tool`` (frame F_n) carries the tool flange (and a twist unit when the last row's
    twist needs a setting); ``payload`` (frame F_n) the ``payload_kg`` point mass.

So the module masses sit at the joints (on the joint axis, at the DH origin), the link
masses along the segments (boxes of the link model's square section ``link_width``)
and the payload at the tool.  Joint-module parts take the inertia of a solid cylinder
of their actuator's diameter and length along the joint axis; link modules that of a
solid box; the tool flange (and a twist unit at the tool) that of the flange's
disk.  The same bodies give the URDF inertials and the static gravity torques,
so the two agree to rounding.  A link module takes the variant of the joint it is
bolted to (joint i's output).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from modsynth.engine.modules.catalog import Catalog
from modsynth.engine.synthesis.kinematics import dh_transform, forward_kinematics
from modsynth.engine.modules.mapping import Mapping


@dataclass(frozen=True)
class Part:
    """A catalog part placed in a body frame.

    kind : actuator | input_casing | output_casing | twist_unit | parallel_link |
    perpendicular_link | tool_flange | payload.  pose : (4, 4) in the body frame.
    shape : ("cylinder", (radius, length)) | ("box", (sx, sy, sz)) | None [m].
    joint : 1-based joint the part belongs to (0 for the payload).
    drawn : whether the shape is also a visual/collision element; the casings and twist
    unit of a joint module share its actuator's cylinder, which is drawn once.
    """

    kind: str
    variant: Optional[str]
    joint: int
    mass: float
    pose: np.ndarray
    shape: Optional[tuple]
    length: Optional[float] = None
    drawn: bool = True

    def inertia(self) -> np.ndarray:
        """(3, 3) inertia [kg m^2] about the part's COM, in the body frame."""
        if self.shape is None:
            return np.zeros((3, 3))
        kind, dims = self.shape
        if kind == "cylinder":
            r, h = dims
            Il = np.diag([(3 * r**2 + h**2) / 12, (3 * r**2 + h**2) / 12, r**2 / 2]) * self.mass
        else:
            sx, sy, sz = dims
            Il = np.diag([sy**2 + sz**2, sx**2 + sz**2, sx**2 + sy**2]) * self.mass / 12
        R = self.pose[:3, :3]
        return R @ Il @ R.T


@dataclass
class Body:
    """A URDF link: name, the joint count that moves it (0 = fixed), its parts."""

    name: str
    joint: int
    parts: list[Part] = field(default_factory=list)

    @property
    def mass(self) -> float:
        return float(sum(p.mass for p in self.parts))

    @property
    def com(self) -> np.ndarray:
        """(3,) [m] in the body frame (origin for a massless body)."""
        m = self.mass
        if m <= 0:
            return np.zeros(3)
        return sum(p.mass * p.pose[:3, 3] for p in self.parts) / m

    @property
    def inertia(self) -> np.ndarray:
        """(3, 3) [kg m^2] about :attr:`com`, body axes (parallel-axis theorem)."""
        c = self.com
        out = np.zeros((3, 3))
        for p in self.parts:
            r = p.pose[:3, 3] - c
            out += p.inertia() + p.mass * (r @ r * np.eye(3) - np.outer(r, r))
        return out


def drawn_parts(body: Body) -> list[Part]:
    """The parts of ``body`` that are visual/collision elements."""
    return [p for p in body.parts if p.drawn and p.shape is not None]


def joint_origin(row: np.ndarray) -> np.ndarray:
    """Tz(d) Tx(a) Rx(alpha) of a DH row (a, alpha, d): the next joint in link frame (4, 4)."""
    return dh_transform(row[0], row[1], row[2], 0.0)


def _translate(x: float, y: float, z: float, R: Optional[np.ndarray] = None) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = (x, y, z)
    if R is not None:
        T[:3, :3] = R
    return T


def _joint_parts(cat: Catalog, v: str, joint: int, pose: np.ndarray, output: bool) -> list[Part]:
    """Actuator + input casing + twist unit (output False) or the output casing (True)."""
    act = cat.actuators[v]
    cyl = ("cylinder", (act.diameter_m.value / 2, act.length_m.value))
    if output:
        return [Part("output_casing", v, joint, cat.casings[v].output_mass_kg.value, pose, cyl, drawn=False)]
    return [Part("actuator", v, joint, act.mass_kg, pose, cyl),
            Part("input_casing", v, joint, cat.casings[v].input_mass_kg.value, pose, cyl, drawn=False),
            Part("twist_unit", v, joint, cat.twist_unit.mass_kg[v].value, pose, cyl, drawn=False)]


def _link_parts(cat: Catalog, v: str, joint: int, row: np.ndarray, width: float) -> list[Part]:
    """The link modules of one DH row, in series along its d- then a-segment."""
    a, alpha, d = row
    out = []
    start = 0.0
    for L in cat.links.decompose("parallel", d):
        zc = np.sign(d) * (start + L / 2)
        out.append(Part("parallel_link", v, joint, cat.links.parallel.mass(v, L), _translate(0, 0, zc),
                        ("box", (width, width, L)), L))
        start += L
    R = dh_transform(0.0, alpha, 0.0, 0.0)[:3, :3]
    start = 0.0
    for L in cat.links.decompose("perpendicular", a):
        xc = np.sign(a) * (start + L / 2)
        out.append(Part("perpendicular_link", v, joint, cat.links.perpendicular.mass(v, L),
                        _translate(xc, 0, d, R), ("box", (L, width, width)), L))
        start += L
    return out


def build_bodies(mapping: Mapping, variants: str, cat: Catalog, link_width: float,
                 payload_kg: float) -> list[Body]:
    """The bodies base_link, link_1..link_n, tool, payload of a composition."""
    n = mapping.n
    if len(variants) != n or set(variants) - {"H", "L"}:
        raise ValueError(f"variants must be {n} letters H/L, got {variants!r}")
    dh = mapping.dh
    bodies = [Body("base_link", 0, _joint_parts(cat, variants[0], 1, np.eye(4), False))]
    for i in range(n):
        v = variants[i]
        b = Body(f"link_{i + 1}", i + 1, _joint_parts(cat, v, i + 1, np.eye(4), True))
        b.parts += _link_parts(cat, v, i + 1, dh[i], link_width)
        if i + 1 < n:
            b.parts += _joint_parts(cat, variants[i + 1], i + 2, joint_origin(dh[i]), False)
        bodies.append(b)
    tf = cat.tool_flange
    cyl = ("cylinder", (tf.diameter_m.value / 2, tf.thickness_m.value))
    tool = Body("tool", n, [Part("tool_flange", variants[-1], n, cat.tool_flange.mass_kg.value, np.eye(4), cyl)])
    if mapping.twists[-1].method != "none":
        tool.parts.append(Part("twist_unit", variants[-1], n, cat.twist_unit.mass_kg[variants[-1]].value,
                               np.eye(4), cyl, drawn=False))
    bodies.append(tool)
    payload = Body("payload", n)
    if payload_kg > 0:
        payload.parts.append(Part("payload", None, 0, float(payload_kg), np.eye(4), None))
    bodies.append(payload)
    return bodies


def body_poses(dh: np.ndarray, theta: np.ndarray, base: np.ndarray) -> np.ndarray:
    """World poses of the bodies of :func:`build_bodies`, shape (N, n + 3, 4, 4).

    dh : (n, 3); theta : (N, n) [rad]; base : (4, 4) base pose.
    """
    theta = np.atleast_2d(np.asarray(theta, dtype=float))
    return bodies_from_frames(forward_kinematics(dh, theta, base), theta)


def bodies_from_frames(frames: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Body poses (N, n + 3, 4, 4) from DH frames (N, n + 1, 4, 4) and theta (N, n) [rad]:
    base, link_i = F_{i-1} Rz(theta_i) for i = 1..n, tool, payload (at the tool)."""
    links = frames[:, :-1] @ dh_transform(0.0, 0.0, 0.0, theta)
    tool = frames[:, -1:]
    return np.concatenate([frames[:, :1], links, tool, tool], axis=1)


def total_mass(bodies: list[Body], include_payload: bool = False) -> float:
    """Sum of part masses [kg], without the payload unless asked."""
    return float(sum(p.mass for b in bodies for p in b.parts if include_payload or p.kind != "payload"))
