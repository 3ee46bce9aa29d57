"""CoBRA's ``basePlacement`` tolerance, and a task without one, as the spec's ``base_region``.

modsynth's region is a box for the base position (world axes) and an interval for its yaw,
roll and pitch fixed at the nominal's (:class:`engine.spec.BaseRegion`).  A CoBRA base
tolerance is read as the largest such region inside it (every base in the region meets
every bound, by Timor's definitions of :mod:`engine.projections`), so the chosen base is
always a valid CoBRA base placement:

- ``x``/``y``/``z`` in the world frame (or in the nominal frame when the nominal is not
  turned): that axis's interval about the nominal position; ``r_sph`` [0, r]: the cube
  inscribed in the ball (half-width r / sqrt 3) on every axis, intersected with the above;
- ``N_z`` (world, or nominal when the nominal's z is the world's): the yaw interval about
  the nominal yaw; ``Theta_R`` [0, t]: the yaw within [-t, t] of it (a pure yaw's angle);
  ``N_x``/``N_y`` intervals that contain 0 hold (roll and pitch stay the nominal's);
- any other bound pins what it may depend on at the nominal: a position bound the whole
  position, a rotation bound the yaw (noted); an interval without the nominal frees nothing.

A task without ``basePlacement`` leaves the base free in CoBRA: it imports with the base
on the floor plane z = 0, anywhere in the box of the goals' x and y, at any yaw
(:func:`free_region`), and the importer says so.
"""
from __future__ import annotations

from typing import Optional

import numpy as np

from modsynth.engine.synthesis.kinematics import rpy_from_matrix

AXES = ("x", "y", "z")


def placement_region(items: list[tuple[str, float, float, str]], T: np.ndarray,
                     notes: list[str], where: str) -> Optional[dict]:
    """The ``base_region`` of a basePlacement tolerance: items (projection, lo, hi, frame),
    T (4, 4) the nominal base pose; None when no bound frees any part of it."""
    R, p = T[:3, :3], T[:3, 3]
    flat = np.allclose(R, np.eye(3), atol=1e-9)
    upright = abs(float(R[2, 2])) >= 1.0 - 1e-12
    yaw0 = float(rpy_from_matrix(R)[2])
    lo, hi = np.full(3, -np.inf), np.full(3, np.inf)
    ylo, yhi = -np.inf, np.inf
    kept = []
    for name, a, b, frame in items:
        if name in AXES and (frame == "world" or flat):
            k = AXES.index(name)
            lo[k], hi[k] = max(lo[k], a), min(hi[k], b)
        elif name == "r_sph" and a == 0.0:
            h = b / np.sqrt(3.0)
            lo, hi = np.maximum(lo, -h), np.minimum(hi, h)
        elif name == "N_z" and (frame == "world" or upright):
            if frame == "nominal" and R[2, 2] < 0:  # the nominal z is the world's -z: a yaw is -N_z
                a, b = -b, -a
            ylo, yhi = max(ylo, a), min(yhi, b)
        elif name == "Theta_R" and a == 0.0:
            ylo, yhi = max(ylo, -b), min(yhi, b)
        elif name in ("N_x", "N_y") and a <= 0.0 <= b:
            continue  # roll and pitch stay the nominal's, which meets them
        else:
            kept.append(name)
    if kept:  # a bound the region cannot express pins every part of the base it may depend on
        pos = [k for k in kept if k in ("x", "y", "z", "r_cyl", "phi_cyl", "r_sph", "theta", "phi_sph")]
        if pos:
            lo, hi = np.full(3, -np.inf), np.full(3, np.inf)
        if len(pos) < len(kept):
            ylo, yhi = -np.inf, np.inf
        notes.append(f"{where}: {', '.join(kept)} keep the base's {'position' if pos else ''}"
                     f"{' and ' if pos and len(pos) < len(kept) else ''}{'yaw' if len(pos) < len(kept) else ''} "
                     "at the nominal pose (the base region is a box and a yaw interval).")
    # an axis is free where its interval is finite, wide and holds the nominal (the first guess)
    region = {ax: [float(p[k] + lo[k]), float(p[k] + hi[k])] for k, ax in enumerate(AXES)
              if np.isfinite(lo[k]) and np.isfinite(hi[k]) and lo[k] < hi[k] and lo[k] <= 0.0 <= hi[k]}
    if np.isfinite(ylo) and np.isfinite(yhi) and ylo < yhi and ylo <= 0.0 <= yhi:
        region["yaw"] = [yaw0 + ylo, yaw0 + yhi]
    if not region:
        notes.append(f"{where}: the tolerance frees no part of the base: the base stands at its nominal pose.")
        return None
    notes.append(f"{where}: the base may stand anywhere in base_region {region} (inside the tolerance).")
    return region


def free_region(positions: list[list[float]]) -> tuple[dict, dict]:
    """(base_pose, base_region) of a task without basePlacement: on z = 0, in the box of
    the goals' x and y (the centre when they share one), any yaw."""
    P = np.asarray(positions, dtype=float).reshape(-1, 3)
    lo, hi = P[:, :2].min(axis=0), P[:, :2].max(axis=0)
    centre = 0.5 * (lo + hi)
    region: dict = {"yaw": [-np.pi, np.pi]}
    for k, ax in enumerate(("x", "y")):
        if hi[k] > lo[k]:
            region[ax] = [float(lo[k]), float(hi[k])]
    return {"position": [float(centre[0]), float(centre[1]), 0.0], "rpy": [0.0, 0.0, 0.0]}, region
