"""The task of a spec as arrays: the base pose and the TSL targets with their tolerances.

One conversion for every stage (the synthesis objective, the as-built re-solve and the
planning stage's TSL check, the module composition).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from service.spec import TaskSpec
from worker.kinematics import matrix_from_rpy, pose_matrix


def base_matrix(spec: TaskSpec) -> np.ndarray:
    """World pose (4, 4) of the arm's base frame (``spec.base_pose``, URDF rpy) [m]."""
    return pose_matrix(spec.base_pose.position, spec.base_pose.rpy)


@dataclass(frozen=True)
class Targets:
    """The N TSLs of a spec.

    position : (N, 3) [m]; rotation : (N, 3, 3), identity where ``has_orientation`` is
    False (position-only TSLs); has_orientation : (N,) bool; tol_p : (N,) [m];
    tol_o : (N,) [rad] (the spec's defaults where a TSL gives none).
    """

    position: np.ndarray
    rotation: np.ndarray
    has_orientation: np.ndarray
    tol_p: np.ndarray
    tol_o: np.ndarray

    def rotation_or_none(self, k: int) -> np.ndarray | None:
        """Target rotation (3, 3) of TSL k, or None when it is position-only."""
        return self.rotation[k] if self.has_orientation[k] else None


def tsl_targets(spec: TaskSpec) -> Targets:
    """The targets of ``spec.task_locations`` in spec order."""
    tls = spec.task_locations
    tp, to = spec.tolerances()
    return Targets(
        position=np.array([t.position for t in tls], dtype=float).reshape(-1, 3),
        rotation=np.array([matrix_from_rpy(np.asarray(t.orientation_rpy)) if t.orientation_rpy is not None
                           else np.eye(3) for t in tls]),
        has_orientation=np.array([t.orientation_rpy is not None for t in tls]),
        tol_p=np.asarray(tp, dtype=float), tol_o=np.asarray(to, dtype=float))
