"""The prepared task: a spec turned once into what every stage reads.

:func:`prepare_task` makes a :class:`Task` of a validated spec: the base pose, the TSL
targets and tolerances as arrays, the DH bounds, the obstacle scene with its FCL objects
and the module catalog.  The pipeline prepares one per design and hands it to every stage
(synthesis, as-built modules, export, planning), so none of them rebuilds the scene.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Optional

import numpy as np

from modsynth.engine.modules.catalog import Catalog, load_catalog
from modsynth.engine.path_layout import Layout, expand
from modsynth.engine.spec import TaskSpec
from modsynth.engine.synthesis.collision import Scene, build_scene
from modsynth.engine.synthesis.kinematics import pose_matrix
from modsynth.engine.tolerance import Tolerances, tolerances_of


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
    return Targets(position=tol.position, rotation=tol.rotation, has_orientation=tol.oriented,
                   tol_p=tol.reach_radius, tol_o=tol.angle, tol=tol)


@dataclass(frozen=True)
class Task:
    """A spec prepared for the stages (treat every array as read-only).

    spec : the validated spec (its scalar settings: ``link_width``, ``safety_margin``,
    ``seed``, ``planning``, ...).  base : (4, 4) world pose of the arm's base [m].
    targets : the N TSLs (positions (N, 3) [m], rotations (N, 3, 3), tolerances).
    bounds : (4, 2) [lo, hi] of the DH columns a [m], alpha [rad], d [m] and of the joint
    values theta [rad].  scene : the obstacles with their FCL objects.  catalog : the
    module catalog (the default one, or ``spec.catalog`` merged over it).
    """

    spec: TaskSpec
    base: np.ndarray
    targets: Targets
    bounds: np.ndarray
    scene: Scene
    catalog: Catalog
    region: Optional[np.ndarray] = None  # (2, 4) lo, hi of the base's [x, y, z, yaw] (spec.base_region)
    layout: Optional[Layout] = None  # the process paths' rows (engine/path_layout.py); None without paths

    @property
    def wrenches(self) -> Optional[np.ndarray]:
        """(N, 6) [N, N m] the process wrench at each row (None without paths)."""
        return None if self.layout is None else self.layout.wrenches

    def row_name(self, j: int) -> str:
        """'TSL k' or 'path p pose i' of row j (the user's TSL, or a process path's sample)."""
        if self.layout is None:
            return f"TSL {j}"
        r = self.layout.rows[j]
        return f"TSL {r[1]}" if r[0] == "tsl" else f"path {r[1]} pose {r[2]}"

    def spare_unknowns(self, n: int) -> Optional[int]:
        """The unknowns of an n-joint design less the pose components its TSLs fix, by count:
        3n DH entries, n joint values per TSL and the base region's free coordinates, less
        :attr:`Tolerances.fixed_components`.  At 0 the continuous designs are isolated points;
        below 0 the TSLs ask for more equations than the arm has unknowns, and only their
        tolerances leave room.  None for a task with process paths: a path's samples are not
        independent poses (a line at a fixed orientation is traced by a planar arm), so the
        count says nothing there."""
        if self.layout is not None and self.layout.paths:
            return None
        tol = self.targets.tol
        free_base = 0 if self.region is None else int(np.sum(self.region[0] < self.region[1]))
        return 3 * n + n * len(tol.o_kind) + free_base - int(tol.fixed_components.sum())

    def with_starts(self, max_starts: int) -> "Task":
        """The same task with ``spec.max_starts`` replaced (the multi-start count changes
        no prepared array, so the scene and targets are shared)."""
        return replace(self, spec=self.spec.model_copy(update={"max_starts": max_starts}))


def prepare_task(spec: TaskSpec) -> Task:
    """The :class:`Task` of ``spec``: its scene built and its catalog loaded, once.  A spec with
    process paths is expanded (:func:`engine.path_layout.expand`): ``Task.spec`` is then the
    spec of the rows (the TSLs and the paths' samples in visiting order), ``Task.layout`` the rest."""
    spec, layout = expand(spec)
    b = spec.bounds
    region = None if spec.base_region is None else np.array(spec.base_region.free(spec.base_pose), dtype=float)
    return Task(spec=spec, base=base_matrix(spec), targets=tsl_targets(spec),
                bounds=np.array([b.a, b.alpha, b.d, b.theta], dtype=float), scene=build_scene(spec),
                catalog=load_catalog(spec.catalog), region=region, layout=layout)


def base_pose_at(roll_pitch: tuple[float, float], b: np.ndarray) -> dict:
    """The base pose {position [m], rpy [rad]} of a base at [x, y, z, yaw] b (4,) in the base
    region, with the fixed roll and pitch [rad]."""
    return {"position": [float(v) for v in b[:3]], "rpy": [float(roll_pitch[0]), float(roll_pitch[1]), float(b[3])]}


def placed(task: Task, base_pose: Optional[dict]) -> Task:
    """The task with its base at ``base_pose`` ({position [m], rpy [rad]}, a result's choice
    in the base region), the scene and targets shared; the task itself for None."""
    if base_pose is None:
        return task
    pose = task.spec.base_pose.model_validate(base_pose)
    spec = task.spec.model_copy(update={"base_pose": pose})
    return replace(task, spec=spec, base=base_matrix(spec))
