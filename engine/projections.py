"""CoBRA's tolerance projections of a tool pose, with their gradients.

Timor's definitions (timor-python ``src/timor/task/Tolerance.py``, ``utilities/spatial.py``,
``utilities/frames.py``), written anew: a bound is checked on delta = T_d^-1 T (the tool
pose T relative to the nominal T_d), turned into its frame F: "nominal" (delta itself) or
"world" (R_d delta R_d^T).  With u the translation of delta in F (R_d^T (p - p_d) in the
nominal frame, p - p_d in the world frame) and R_F its rotation (R_d^T R, or R R_d^T):

- ``x``, ``y``, ``z``: the components of u;
- ``r_cyl`` = sqrt(u_x^2 + u_y^2), ``phi_cyl`` = atan2(u_y, u_x) (0 on the axis);
- ``r_sph`` = |u|, ``theta`` = arccos(u_z / |u|) (0 at u = 0), ``phi_sph`` = ``phi_cyl``;
- ``N_x``, ``N_y``, ``N_z``: the components of the rotation vector (axis times angle,
  scipy's ``as_rotvec``) of R_F; ``Theta_R``: its angle, the geodesic (frame-free).

Every bound is inclusive.  Gradients are taken with respect to the tool's world position p
and a world rotation perturbation w (R -> exp([w]) R); both turn into F by the same matrix
M (R_d^T, or I), and d rotvec = J_l^-1(r) M dw (the SO(3) left Jacobian's inverse).

Where a projection is not smooth the gradient is one of its one-sided values: ``r_cyl`` and
``r_sph`` at their zero (their kink) take the frame's x and z axis; the angles ``phi_*`` and
``theta`` on the axis, where they are undefined, have zero gradient (the optimizer moves off
it by the other residuals); a rotation vector's gradient is held at its value just below pi,
where it wraps.  The angles' residuals (:func:`deviation`) wrap around +-pi, so an interval
next to the cut is approached from both sides.
"""
from __future__ import annotations

import numpy as np

from modsynth.engine.synthesis.kinematics import log_so3

PROJECTIONS = ("x", "y", "z", "r_cyl", "phi_cyl", "r_sph", "theta", "phi_sph", "N_x", "N_y", "N_z", "Theta_R")
FRAMES = ("nominal", "world")
WRAPPED = (PROJECTIONS.index("phi_cyl"), PROJECTIONS.index("phi_sph"))
#: the range of each projection's values (intervals must lie in it)
RANGE = {"x": (-np.inf, np.inf), "y": (-np.inf, np.inf), "z": (-np.inf, np.inf), "r_cyl": (0.0, np.inf),
         "phi_cyl": (-np.pi, np.pi), "r_sph": (0.0, np.inf), "theta": (0.0, np.pi), "phi_sph": (-np.pi, np.pi),
         "N_x": (-np.pi, np.pi), "N_y": (-np.pi, np.pi), "N_z": (-np.pi, np.pi), "Theta_R": (0.0, np.pi)}
_EPS = 1e-12


def _inv_left_jacobian(r: np.ndarray) -> np.ndarray:
    """J_l^-1 (..., 3, 3) at rotation vectors r (..., 3)."""
    th = np.linalg.norm(r, axis=-1)
    K = np.zeros(r.shape + (3,))
    K[..., 0, 1], K[..., 0, 2], K[..., 1, 2] = -r[..., 2], r[..., 1], -r[..., 0]
    K[..., 1, 0], K[..., 2, 0], K[..., 2, 1] = r[..., 2], -r[..., 1], r[..., 0]
    t = np.clip(th, 1e-6, np.pi - 1e-6)
    c = np.where(th < 1e-6, 1.0 / 12.0, 1.0 / t**2 - (1.0 + np.cos(t)) / (2.0 * t * np.sin(t)))
    return np.eye(3) - 0.5 * K + c[..., None, None] * (K @ K)


def frame_maps(Rd: np.ndarray, frame: np.ndarray) -> np.ndarray:
    """M (N, B, 3, 3): world -> bound frame (R_d^T for "nominal" = 0, I for "world" = 1).
    Rd (N, 3, 3) nominal rotations, frame (N, B) int."""
    nom = np.swapaxes(Rd, 1, 2)[:, None]
    return np.where((frame == 1)[..., None, None], np.eye(3), nom)


def project(code: np.ndarray, frame: np.ndarray, pd: np.ndarray, Rd: np.ndarray, T: np.ndarray,
            grad: bool = False):
    """Projection values f (N, B) of tool poses T (N, 4, 4) for bounds (code, frame) (N, B)
    (code -1: none, value 0) about nominals pd (N, 3) [m], Rd (N, 3, 3); with ``grad`` also
    (df/dp (N, B, 3) [1/m or rad/m], df/dw (N, B, 3) [1/rad or 1])."""
    M = frame_maps(Rd, frame)
    u = np.einsum("nbij,nj->nbi", M, T[:, :3, 3] - pd)
    R_nom = np.swapaxes(Rd, 1, 2) @ T[:, :3, :3]
    R_wld = T[:, :3, :3] @ np.swapaxes(Rd, 1, 2)
    r = np.where((frame == 1)[..., None], log_so3(R_wld)[:, None], log_so3(R_nom)[:, None])  # (N, B, 3)
    x, y, z = u[..., 0], u[..., 1], u[..., 2]
    rc = np.hypot(x, y)
    rs = np.linalg.norm(u, axis=-1)
    phi = np.where(rc > 0, np.arctan2(y, x), 0.0)
    theta = np.where(rs > 0, np.arctan2(rc, z), 0.0)
    ang = np.linalg.norm(r, axis=-1)
    allv = np.stack([x, y, z, rc, phi, rs, theta, phi, r[..., 0], r[..., 1], r[..., 2], ang], axis=-1)
    k = np.clip(code, 0, len(PROJECTIONS) - 1)
    f = np.where(code >= 0, np.take_along_axis(allv, k[..., None], axis=-1)[..., 0], 0.0)
    if not grad:
        return f
    du = np.zeros(u.shape[:-1] + (12, 3))  # d value / d u (in the frame), per projection
    dr = np.zeros_like(du)  # d value / d rotvec (in the frame)
    du[..., 0, 0] = du[..., 1, 1] = du[..., 2, 2] = 1.0
    rcs = np.maximum(rc, _EPS)
    du[..., 3, :] = np.where((rc > _EPS)[..., None], np.stack([x / rcs, y / rcs, 0 * x], -1), [1.0, 0.0, 0.0])
    dphi = np.where((rc > _EPS)[..., None], np.stack([-y / rcs**2, x / rcs**2, 0 * x], -1), 0.0)
    du[..., 4, :] = du[..., 7, :] = dphi
    rss = np.maximum(rs, _EPS)
    du[..., 5, :] = np.where((rs > _EPS)[..., None], u / rss[..., None], [0.0, 0.0, 1.0])
    dth = np.stack([z * x / rcs, z * y / rcs, -rc], -1) / rss[..., None] ** 2
    du[..., 6, :] = np.where((rc > _EPS)[..., None], dth, 0.0)
    dr[..., 8, 0] = dr[..., 9, 1] = dr[..., 10, 2] = 1.0
    dr[..., 11, :] = np.where((ang > _EPS)[..., None], r / np.maximum(ang, _EPS)[..., None], 0.0)
    pick = np.where((code >= 0)[..., None], np.take_along_axis(du, k[..., None, None], axis=-2)[..., 0, :], 0.0)
    pick_r = np.where((code >= 0)[..., None], np.take_along_axis(dr, k[..., None, None], axis=-2)[..., 0, :], 0.0)
    Jinv = _inv_left_jacobian(r)
    dfdp = np.einsum("nbi,nbij->nbj", pick, M)
    dfdw = np.einsum("nbi,nbij,nbjk->nbk", pick_r, Jinv, M)
    return f, dfdp, dfdw


def deviation(code: np.ndarray, f: np.ndarray, centre: np.ndarray) -> np.ndarray:
    """f - centre (N, B), wrapped into [-pi, pi) for the angles phi_cyl and phi_sph."""
    d = f - centre
    wrap = np.isin(code, WRAPPED)
    return np.where(wrap, np.mod(d + np.pi, 2 * np.pi) - np.pi, d)
