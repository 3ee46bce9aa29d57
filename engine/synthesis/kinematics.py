"""Kinematics of a standard (distal) DH chain, vectorized over configurations.

Convention: T_i = Rz(theta_i) . Tz(d_i) . Tx(a_i) . Rx(alpha_i), composed after the
base pose, so T_tool = T_base . T_1 ... T_n.  Lengths in m, angles in rad, Euler
angles are URDF rpy (fixed X, then Y, then Z: R = Rz(y) Ry(p) Rx(r)).

The DH table is an array ``dh`` of shape (n, 3) with columns (a, alpha, d).
"""
from __future__ import annotations

import numpy as np


def dh_from_rows(rows) -> np.ndarray:
    """DH table (n, 3) [a, alpha, d] from result.json rows [{a, alpha, d}]."""
    return np.array([[r["a"], r["alpha"], r["d"]] for r in rows], dtype=float).reshape(-1, 3)


def dh_to_rows(dh: np.ndarray) -> list[dict]:
    """result.json rows [{a [m], alpha [rad], d [m]}] of a DH table (n, 3)."""
    return [{"a": float(r[0]), "alpha": float(r[1]), "d": float(r[2])} for r in np.asarray(dh, dtype=float)]


def is_full_turn(lo, hi):
    """Whether joint ranges [lo, hi] [rad] span a whole turn (the joint is continuous).

    lo, hi : scalars or arrays of one shape; returns bool or a bool array.
    """
    return np.asarray(hi) - np.asarray(lo) >= 2.0 * np.pi - 1e-9


def matrix_from_rpy(rpy: np.ndarray) -> np.ndarray:
    """Rotation matrix from URDF rpy.

    rpy : array, shape (..., 3) [rad].  Returns shape (..., 3, 3).
    """
    rpy = np.asarray(rpy, dtype=float)
    r, p, y = rpy[..., 0], rpy[..., 1], rpy[..., 2]
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    R = np.empty(rpy.shape[:-1] + (3, 3))
    R[..., 0, 0] = cy * cp
    R[..., 0, 1] = cy * sp * sr - sy * cr
    R[..., 0, 2] = cy * sp * cr + sy * sr
    R[..., 1, 0] = sy * cp
    R[..., 1, 1] = sy * sp * sr + cy * cr
    R[..., 1, 2] = sy * sp * cr - cy * sr
    R[..., 2, 0] = -sp
    R[..., 2, 1] = cp * sr
    R[..., 2, 2] = cp * cr
    return R


def rpy_from_matrix(R: np.ndarray) -> np.ndarray:
    """URDF rpy [rad], shape (3,), of a rotation matrix R (3, 3)."""
    R = np.asarray(R, dtype=float)
    pitch = np.arctan2(-R[2, 0], np.hypot(R[0, 0], R[1, 0]))
    if np.hypot(R[0, 0], R[1, 0]) < 1e-12:  # gimbal lock: put everything in yaw
        return np.array([0.0, pitch, np.arctan2(-R[0, 1], R[1, 1])])
    return np.array([np.arctan2(R[2, 1], R[2, 2]), pitch, np.arctan2(R[1, 0], R[0, 0])])


def pose_matrix(position, rpy) -> np.ndarray:
    """Homogeneous transform (4, 4) from position [m] (3,) and URDF rpy [rad] (3,)."""
    T = np.eye(4)
    T[:3, :3] = matrix_from_rpy(np.asarray(rpy, dtype=float))
    T[:3, 3] = np.asarray(position, dtype=float)
    return T


def dh_transform(a, alpha, d, theta) -> np.ndarray:
    """Standard DH transform Rz(theta) Tz(d) Tx(a) Rx(alpha).

    All arguments broadcast to a common shape S; returns shape S + (4, 4).
    """
    a, alpha, d, theta = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (a, alpha, d, theta)))
    ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
    T = np.zeros(a.shape + (4, 4))
    T[..., 0, 0] = ct
    T[..., 0, 1] = -st * ca
    T[..., 0, 2] = st * sa
    T[..., 0, 3] = a * ct
    T[..., 1, 0] = st
    T[..., 1, 1] = ct * ca
    T[..., 1, 2] = -ct * sa
    T[..., 1, 3] = a * st
    T[..., 2, 1] = sa
    T[..., 2, 2] = ca
    T[..., 2, 3] = d
    T[..., 3, 3] = 1.0
    return T


def forward_kinematics(dh: np.ndarray, theta: np.ndarray, base: np.ndarray | None = None) -> np.ndarray:
    """All joint frames of the chain.

    dh : array, shape (n, 3), columns (a [m], alpha [rad], d [m]).
    theta : array, shape (N, n) [rad] (or (n,) for one configuration).
    base : array, shape (4, 4), the base pose; identity when None.
    Returns frames, shape (N, n + 1, 4, 4): frame 0 is the base, frame n the tool.
    """
    dh = np.asarray(dh, dtype=float).reshape(-1, 3)
    theta = np.atleast_2d(np.asarray(theta, dtype=float))
    N, n = theta.shape
    if n != dh.shape[0]:
        raise ValueError(f"theta has {n} joints but dh has {dh.shape[0]} rows")
    Ts = dh_transform(dh[:, 0], dh[:, 1], dh[:, 2], theta)  # (N, n, 4, 4)
    frames = np.empty((N, n + 1, 4, 4))
    frames[:, 0] = np.eye(4) if base is None else base
    for i in range(n):
        frames[:, i + 1] = frames[:, i] @ Ts[:, i]
    return frames


def cross(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Cross product over the last axis (..., 3), broadcasting; faster than np.cross."""
    u0, u1, u2 = u[..., 0], u[..., 1], u[..., 2]
    v0, v1, v2 = v[..., 0], v[..., 1], v[..., 2]
    return np.stack([u1 * v2 - u2 * v1, u2 * v0 - u0 * v2, u0 * v1 - u1 * v0], axis=-1)


def log_so3(R: np.ndarray) -> np.ndarray:
    """Rotation vector (axis * angle) [rad] of rotation matrices R (..., 3, 3) -> (..., 3)."""
    R = np.asarray(R, dtype=float)
    tr = np.clip((np.trace(R, axis1=-2, axis2=-1) - 1.0) / 2.0, -1.0, 1.0)
    ang = np.arccos(tr)
    w = np.stack([R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]], -1)
    s = np.sin(ang)
    out = np.empty(w.shape)
    small = ang < 1e-6
    near_pi = ang > np.pi - 1e-4
    regular = ~(small | near_pi)
    out[regular] = w[regular] * (ang[regular] / (2.0 * s[regular]))[..., None]
    out[small] = 0.5 * w[small]
    if np.any(near_pi):
        Rp = R[near_pi]
        B = (Rp + np.swapaxes(Rp, -1, -2)) / 2.0 - np.eye(3) * ((np.trace(Rp, axis1=-2, axis2=-1) - 1) / 2)[..., None, None]
        # axis from the column of largest norm of (R + R^T)/2 - cos(ang) I = (1 - cos) u u^T
        cols = np.linalg.norm(B, axis=-2)
        k = np.argmax(cols, axis=-1)
        u = B[np.arange(len(k)), :, k]
        u /= np.linalg.norm(u, axis=-1, keepdims=True)
        sign = np.where(np.sum(u * w[near_pi], -1) < 0, -1.0, 1.0)
        out[near_pi] = u * (sign * ang[near_pi])[..., None]
    return out


def rotation_geodesic(R_a: np.ndarray, R_b: np.ndarray) -> np.ndarray:
    """Geodesic angle [rad] in [0, pi] between rotations (..., 3, 3) -> (...)."""
    M = np.swapaxes(R_a, -1, -2) @ R_b
    tr = np.clip((np.trace(M, axis1=-2, axis2=-1) - 1.0) / 2.0, -1.0, 1.0)
    return np.arccos(tr)


def elementary_screws(dh: np.ndarray, frames: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The world-frame screw of every DH parameter, in chain order.

    For joint i (0-based) the elementary motions are, in order,
    theta_i (rotation about z_{i-1} through o_{i-1}), d_i (translation along
    z_{i-1}), a_i (translation along x_i), alpha_i (rotation about x_i through o_i).

    dh : (n, 3); frames : (N, n + 1, 4, 4) from :func:`forward_kinematics`.
    Returns (axis, point, is_rot): axis (N, 4n, 3) unit vectors, point (N, 4n, 3) [m],
    is_rot (4n,) bool.  Motion index m = 4 i + k with k = 0 theta, 1 d, 2 a, 3 alpha.
    """
    N, n1 = frames.shape[:2]
    n = n1 - 1
    z_prev = frames[:, :-1, :3, 2]
    o_prev = frames[:, :-1, :3, 3]
    x_i = frames[:, 1:, :3, 0]
    o_i = frames[:, 1:, :3, 3]
    axis = np.stack([z_prev, z_prev, x_i, x_i], axis=2).reshape(N, 4 * n, 3)
    point = np.stack([o_prev, o_prev, o_i, o_i], axis=2).reshape(N, 4 * n, 3)
    is_rot = np.tile(np.array([True, False, False, True]), n)
    return axis, point, is_rot


def point_velocities(axis: np.ndarray, point: np.ndarray, is_rot: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Velocity of points p under each elementary motion.

    axis, point : (N, M, 3); is_rot : (M,); p : (N, K, 3).
    Returns v : (N, K, M, 3) where v[j, k, m] = d p_k / d q_m if p_k moves with motion m
    (the caller masks motions that come after the body of p_k in the chain).
    """
    rel = p[:, :, None, :] - point[:, None, :, :]
    rot = cross(axis[:, None, :, :], rel)
    trans = np.broadcast_to(axis[:, None, :, :], rot.shape)
    return np.where(is_rot[None, None, :, None], rot, trans)


def normal_velocities(axis: np.ndarray, point: np.ndarray, is_rot: np.ndarray, p: np.ndarray,
                      normal: np.ndarray) -> np.ndarray:
    """``normal_k . v[j, k, m]`` of :func:`point_velocities` without forming v: (N, K, M).

    For a rotation about the line (axis, point), n . (axis x (p - point)) =
    axis . (p x n) - n . (axis x point) (Pluecker coordinates: two batched products);
    for a translation, n . axis.  normal : (N, K, 3)."""
    at = np.swapaxes(axis, 1, 2)  # (N, 3, M)
    along = normal @ at
    turn = cross(p, normal) @ at - normal @ np.swapaxes(cross(axis, point), 1, 2)
    return np.where(is_rot[None, None, :], turn, along)
