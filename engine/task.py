"""The task of a spec as arrays: the base pose and the TSL targets with their tolerances.

One conversion for every stage (the synthesis objective, the as-built re-solve and the
planning stage's TSL check, the module composition).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from engine.spec import TaskSpec
from engine.synthesis.kinematics import pose_matrix
from engine.tolerance import Tolerances, tolerances_of


def base_matrix(spec: TaskSpec) -> np.ndarray:
    """World pose (4, 4) of the arm's base frame (``spec.base_pose``, URDF rpy) [m]."""
    return pose_matrix(spec.base_pose.position, spec.base_pose.rpy)


@dataclass(frozen=True)
class Targets:
    """The N TSLs of a spec.

    position : (N, 3) [m]; rotation : (N, 3, 3), identity where ``has_orientation`` is
    False (position-only TSLs); has_orientation : (N,) bool (a geodesic or tool-axis
    tolerance); tol : the tolerance model (every check goes through it); tol_p : (N,) [m]
    how far the position region reaches from the TSL (the sphere's radius; inf for a free
    interval axis); tol_o : (N,) [rad] the orientation angle (the spec's defaults where a
    TSL gives none).
    """

    position: np.ndarray
    rotation: np.ndarray
    has_orientation: np.ndarray
    tol_p: np.ndarray
    tol_o: np.ndarray
    tol: Tolerances

    def rotation_or_none(self, k: int) -> np.ndarray | None:
        """Target rotation (3, 3) of TSL k, or None when it is position-only."""
        return self.rotation[k] if self.has_orientation[k] else None


def tsl_targets(spec: TaskSpec) -> Targets:
    """The targets of ``spec.task_locations`` in spec order."""
    tol = tolerances_of(spec)
    return Targets(position=tol.position, rotation=tol.rotation, has_orientation=tol.o_kind != 0,
                   tol_p=tol.reach_radius, tol_o=tol.angle, tol=tol)
