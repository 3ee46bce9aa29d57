"""CoBRA's tolerance projections re-done from Timor's definitions for the tests, apart from
modsynth (no engine import): timor-python ``src/timor/task/Tolerance.py`` (each Spatial
tolerance checks its projection of delta = T_d^-1 T, turned into its frame, inclusive up to
a rounding error of 1e-12), ``utilities/frames.py`` (the world frame: R_d delta R_d^T; the
nominal frame: delta), ``utilities/spatial.py`` (cartesian2cylindrical: phi = +-arccos(x / r)
by the sign of y, 0 at r = 0; cartesian2spherical: theta = arccos(z / r), phi by arctan(y / x)
and its quadrant branches, all 0 at r = 0) and ``transformation.py`` (axis angles: scipy's
rotvec; Theta_R its norm).
"""
from __future__ import annotations

import math

import numpy as np
from scipy.spatial.transform import Rotation

ROUNDING = 1e-12


def _cylindrical(x: float, y: float, z: float) -> tuple[float, float, float]:
    r = (x ** 2 + y ** 2) ** 0.5
    if r == 0:
        phi = 0.0
    elif y >= 0:
        phi = math.acos(x / r)
    else:
        phi = -math.acos(x / r)
    return r, phi, z


def _spherical(x: float, y: float, z: float) -> tuple[float, float, float]:
    r = (x ** 2 + y ** 2 + z ** 2) ** 0.5
    if r == 0:
        return 0.0, 0.0, 0.0
    theta = math.acos(z / r)
    if x == 0:
        phi = 0.0 if y == 0 else (math.pi / 2 if y > 0 else -math.pi / 2)
    elif x > 0:
        phi = math.atan(y / x)
    else:
        phi = math.atan(y / x) + (math.pi if y >= 0 else -math.pi)
    return r, theta, phi


def value(name: str, frame: str, Td: np.ndarray, T: np.ndarray) -> float:
    """The projection ``name`` in ``frame`` of the tool pose T (4, 4) about the nominal Td (4, 4)."""
    delta = np.linalg.inv(Td) @ T
    if frame == "world":
        A = np.eye(4)
        A[:3, :3] = Td[:3, :3]
        delta = A @ delta @ A.T
    x, y, z = (float(c) for c in delta[:3, 3])
    if name in ("x", "y", "z"):
        return {"x": x, "y": y, "z": z}[name]
    if name in ("r_cyl", "phi_cyl"):
        return _cylindrical(x, y, z)[0 if name == "r_cyl" else 1]
    if name in ("r_sph", "theta", "phi_sph"):
        return _spherical(x, y, z)[("r_sph", "theta", "phi_sph").index(name)]
    rv = Rotation.from_matrix(delta[:3, :3]).as_rotvec()
    if name == "Theta_R":
        return float(np.linalg.norm(rv))
    return float(rv[("N_x", "N_y", "N_z").index(name)])


def valid(Td: np.ndarray, T: np.ndarray, bounds: list[dict]) -> bool:
    """Whether T meets every bound {projection, interval, frame} (Timor's Composed: AND)."""
    return not misses(Td, T, bounds)


def misses(Td: np.ndarray, T: np.ndarray, bounds: list[dict]) -> list[str]:
    out = []
    for b in bounds:
        v = value(b["projection"], b.get("frame", "nominal"), Td, T)
        lo, hi = b["interval"]
        if not lo - ROUNDING <= v <= hi + ROUNDING:
            out.append(f"{b['projection']} ({b.get('frame', 'nominal')}) = {v:.6f} outside [{lo}, {hi}]")
    return out
