"""A serial chain of revolute joints: its fixed transforms, axes and limits, forward
kinematics and the geometric Jacobian, batched.

The chain is ``T_tool = base . prod_i (F_i . Rot(axis_i, q_i)) . F_tool``; it is built
from a DH table (:meth:`Chain.from_dh`, same convention as :mod:`engine.synthesis.kinematics`)
or from the revolute joints of a URDF (:meth:`Chain.from_urdf`).  Lengths in m,
angles in rad.
"""
from __future__ import annotations

import io
from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np

from modsynth.engine.synthesis.kinematics import cross, dh_transform


@dataclass(frozen=True)
class Chain:
    """A serial chain of revolute joints.

    fixed : (n + 1, 4, 4) fixed transforms; ``fixed[i]`` precedes joint i and
        ``fixed[n]`` is the tool offset after the last joint.
    axes : (n, 3) unit joint axes in the joint frames.
    lower, upper : (n,) joint limits [rad].
    base : (4, 4) base pose.
    joint_names : n names.
    """

    fixed: np.ndarray
    axes: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    base: np.ndarray
    joint_names: tuple

    def __post_init__(self) -> None:
        # constants of the inner loop: Rodrigues' K and K^2 per axis, axes before the joint
        ax = np.asarray(self.axes, dtype=float)
        K = np.zeros((len(ax), 3, 3))
        K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -ax[:, 2], ax[:, 1], -ax[:, 0]
        K[:, 1, 0], K[:, 2, 0], K[:, 2, 1] = ax[:, 2], -ax[:, 1], ax[:, 0]
        object.__setattr__(self, "_K", K)
        object.__setattr__(self, "_K2", K @ K)
        object.__setattr__(self, "_eye4", np.eye(4))
        object.__setattr__(self, "_axes_prev", np.einsum("nij,nj->ni", self.fixed[:-1, :3, :3], ax))
        object.__setattr__(self, "_tracik", {})  # TRAC-IK solvers by (timeout, epsilon)

    @property
    def n(self) -> int:
        return len(self.axes)

    @classmethod
    def from_dh(cls, dh: np.ndarray, limits: Optional[np.ndarray] = None,
                base: Optional[np.ndarray] = None) -> "Chain":
        """Chain of a DH table ``dh`` (n, 3) with columns (a [m], alpha [rad], d [m]).

        limits : (n, 2) [rad], default [-pi, pi] for every joint.  base : (4, 4).
        """
        dh = np.asarray(dh, dtype=float)
        if dh.ndim != 2 or dh.shape[1] != 3:
            raise ValueError(f"dh must have shape (n, 3), got {dh.shape}")
        n = len(dh)
        lim = _limits(limits, n)
        fixed = np.empty((n + 1, 4, 4))
        fixed[0] = np.eye(4)
        fixed[1:] = dh_transform(dh[:, 0], dh[:, 1], dh[:, 2], np.zeros(n))
        axes = np.tile([0.0, 0.0, 1.0], (n, 1))
        names = tuple(f"joint_{i + 1}" for i in range(n))
        return cls(fixed, axes, lim[:, 0], lim[:, 1], _base(base), names)

    @classmethod
    def from_urdf(cls, urdf: str, base_link: str, tip_link: str) -> "Chain":
        """Chain from ``base_link`` to ``tip_link`` of a URDF (file path or XML text).

        Fixed joints fold into the fixed transforms; revolute and continuous joints
        become chain joints (continuous ones get limits [-pi, pi]).  Prismatic and other
        joint types raise ValueError.
        """
        import yourdfpy

        src = io.StringIO(urdf) if urdf.lstrip().startswith("<") else urdf
        robot = yourdfpy.URDF.load(src, build_scene_graph=False, load_meshes=False)
        by_child = {j.child: j for j in robot.robot.joints}
        joints = []
        link = tip_link
        while link != base_link:
            if link not in by_child:
                raise ValueError(f"no joint chain from {base_link!r} to {tip_link!r} (stuck at {link!r})")
            joints.append(by_child[link])
            link = by_child[link].parent
        return cls._from_joints(joints[::-1])

    @classmethod
    def _from_joints(cls, joints: Sequence) -> "Chain":
        fixed, axes, lo, hi, names = [], [], [], [], []
        acc = np.eye(4)
        for j in joints:
            origin = np.eye(4) if j.origin is None else np.asarray(j.origin, dtype=float)
            acc = acc @ origin
            if j.type == "fixed":
                continue
            if j.type not in ("revolute", "continuous"):
                raise ValueError(f"joint {j.name!r}: type {j.type!r} is not supported (revolute only)")
            axis = np.asarray(j.axis if j.axis is not None else [1.0, 0.0, 0.0], dtype=float)
            fixed.append(acc)
            axes.append(axis / np.linalg.norm(axis))
            has_lim = j.type == "revolute" and j.limit is not None and j.limit.lower is not None
            lo.append(float(j.limit.lower) if has_lim else -np.pi)
            hi.append(float(j.limit.upper) if has_lim else np.pi)
            names.append(j.name)
            acc = np.eye(4)
        fixed.append(acc)
        return cls(np.array(fixed), np.array(axes).reshape(-1, 3), np.array(lo), np.array(hi),
                   np.eye(4), tuple(names))

    def fk(self, q: np.ndarray) -> np.ndarray:
        """Tool pose (4, 4) at joint values q (n,) [rad]."""
        return self.fk_jacobian(np.asarray(q, dtype=float)[None])[0][0]

    def fk_jacobian(self, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Tool poses (B, 4, 4) and world-frame geometric Jacobians (B, 6, n) at Q (B, n).

        Rows of J are (v [m/rad], w).  Vectorized over the batch: the IK runs many
        restarts at once.
        """
        Q = np.asarray(Q, dtype=float)
        B, n = Q.shape
        R = np.broadcast_to(self._eye4, (B, n, 4, 4)).copy()
        R[:, :, :3, :3] += np.sin(Q)[..., None, None] * self._K + (1.0 - np.cos(Q))[..., None, None] * self._K2
        M = self.fixed[:-1] @ R  # (B, n, 4, 4)
        prev = np.empty((B, n, 4, 4))
        T = np.broadcast_to(self.base, (B, 4, 4))
        for i in range(n):
            prev[:, i] = T
            T = T @ M[:, i]
        T = T @ self.fixed[-1]
        # joint i's axis and origin: frame prev[i] . fixed[i] (its rotation keeps the axis)
        z = (prev[..., :3, :3] @ self._axes_prev[..., None])[..., 0]  # (B, n, 3)
        o = (prev[..., :3, :] @ self.fixed[:-1, :, 3, None])[..., 0]
        r = T[:, None, :3, 3] - o
        J = np.empty((B, 6, n))
        J[:, :3] = np.swapaxes(cross(z, r), 1, 2)
        J[:, 3:] = np.swapaxes(z, 1, 2)
        return T, J


def _limits(limits: Optional[np.ndarray], n: int) -> np.ndarray:
    if limits is None:
        return np.tile([-np.pi, np.pi], (n, 1))
    lim = np.asarray(limits, dtype=float)
    if lim.shape != (n, 2) or np.any(lim[:, 0] > lim[:, 1]):
        raise ValueError(f"limits must have shape ({n}, 2) with lo <= hi, got {lim.shape}")
    return lim


def _base(base: Optional[np.ndarray]) -> np.ndarray:
    if base is None:
        return np.eye(4)
    b = np.asarray(base, dtype=float)
    if b.shape != (4, 4):
        raise ValueError(f"base must have shape (4, 4), got {b.shape}")
    return b
