"""The task spec: the JSON body of ``POST /designs`` and of ``modsynth design SPEC.json``.

Pure pydantic (no FastAPI, no SQLAlchemy), so the worker's stages can import it.
Units are SI: lengths in m, angles in rad, masses in kg.  Euler angles are URDF
rpy (fixed axes X, then Y, then Z).

Documented limits (a spec beyond them is rejected, naming the field):
``MAX_TASK_LOCATIONS`` locations, ``MAX_OBSTACLES`` obstacles,
``MAX_MESH_VERTICES`` / ``MAX_MESH_FACES`` per mesh, ``MAX_DOF`` joints, and at most
``MAX_TSL_OBSTACLE_PAIRS`` (task location, obstacle) pairs, which bounds the number of
clearance constraints of the synthesis.
"""
from __future__ import annotations

import math
from typing import Annotated, Literal, Optional, Union

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from modsynth.engine.limits import (  # noqa: F401 (the limits and error formatting are re-exported: the spec's API)
    MAX_ANGLE_RAD, MAX_COORD_M, MAX_DOF, MAX_MESH_FACES, MAX_MESH_VERTICES, MAX_NAME_LENGTH, MAX_NESTING,
    MAX_OBSTACLES, MAX_PATH_SAMPLES, MAX_TASK_LOCATIONS, MAX_TSL_OBSTACLE_PAIRS, MIN_TOLERANCE, error_field, format_validation_error)
from modsynth.engine.modules.catalog import load_catalog
from modsynth.engine.returns import fill_returns, return_sources


def _depth(node: object) -> int:
    """How deeply ``node``'s dicts and lists nest (iterative: any depth is measured safely)."""
    deepest, stack = 0, [(node, 1)]
    while stack:
        n, d = stack.pop()
        if isinstance(n, (dict, list)):
            deepest = max(deepest, d)
            stack.extend((v, d + 1) for v in (n.values() if isinstance(n, dict) else n))
    return deepest

from modsynth.engine.spec_tsl import (  # noqa: F401 (re-exported: the spec's API)
    PI, Interval, PositionIntervals, Pose, TaskLocation, TolerancedPose, ToleranceBound, ToolAxis, Vec3, _Model,
    _angles, _coordinates, _finite)
from modsynth.engine.spec_path import MAX_PATHS, ProcessPath, Wrench  # noqa: F401 (re-exported)


class BoxObstacle(Pose):  # position, rpy: the pose
    """A solid box of ``size`` [m] (x, y, z), centered at ``position``."""

    type: Literal["box"]
    name: Optional[str] = Field(default=None, max_length=MAX_NAME_LENGTH)
    size: Vec3

    @field_validator("size")
    @classmethod
    def _check_size(cls, v: list[float]) -> list[float]:
        _finite(v, "size [m]", 2 * MAX_COORD_M)
        if any(s < MIN_TOLERANCE for s in v):
            raise ValueError(f"box sizes must be at least {MIN_TOLERANCE:g} m, got {v}")
        return v


class MeshObstacle(Pose):  # position, rpy: the pose
    """A triangle mesh (a surface, as in FCL and MoveIt): ``vertices`` [m] in its own frame,
    ``faces`` indexing them."""

    type: Literal["mesh"]
    name: Optional[str] = Field(default=None, max_length=MAX_NAME_LENGTH)
    vertices: list[Vec3] = Field(min_length=3, max_length=MAX_MESH_VERTICES)
    faces: list[Annotated[list[int], Field(min_length=3, max_length=3)]] = Field(
        min_length=1, max_length=MAX_MESH_FACES
    )

    @field_validator("vertices")
    @classmethod
    def _check_vertices(cls, v: list[list[float]]) -> list[list[float]]:
        for i, p in enumerate(v):
            if not all(math.isfinite(c) for c in p):
                raise ValueError(f"vertex {i} is not finite: {p}")
            if not all(abs(c) <= MAX_COORD_M for c in p):
                raise ValueError(f"vertex {i} has a coordinate beyond +-{MAX_COORD_M:g} m: {p}")
        return v

    @model_validator(mode="after")
    def _check_faces(self) -> "MeshObstacle":
        nv = len(self.vertices)
        for i, f in enumerate(self.faces):
            bad = [k for k in f if k < 0 or k >= nv]
            if bad:
                raise ValueError(
                    f"faces: faces[{i}] indexes vertex {bad[0]} outside vertices (0..{nv - 1})"
                )
        return self


class CylinderObstacle(Pose):  # position, rpy: the pose
    """A solid cylinder of ``radius`` [m] and ``length`` [m] along its local z axis,
    centered at ``position`` (as FCL's and URDF's cylinders)."""

    type: Literal["cylinder"]
    name: Optional[str] = Field(default=None, max_length=MAX_NAME_LENGTH)
    radius: float = Field(ge=MIN_TOLERANCE, le=MAX_COORD_M)
    length: float = Field(ge=MIN_TOLERANCE, le=2 * MAX_COORD_M)


class SphereObstacle(Pose):  # position, rpy: the pose
    """A solid sphere of ``radius`` [m] centered at ``position`` (``rpy`` is accepted
    for uniformity and changes nothing)."""

    type: Literal["sphere"]
    name: Optional[str] = Field(default=None, max_length=MAX_NAME_LENGTH)
    radius: float = Field(ge=MIN_TOLERANCE, le=MAX_COORD_M)


Obstacle = Annotated[Union[BoxObstacle, MeshObstacle, CylinderObstacle, SphereObstacle],
                     Field(discriminator="type")]


def _check_range(v: list[float], limit: float = MAX_COORD_M) -> list[float]:
    _finite(v, "bound", limit)
    if v[0] > v[1]:
        raise ValueError(f"lo > hi: [{v[0]}, {v[1]}]")
    return v


class Bounds(_Model):
    """Bounds on the DH parameters: a, d [m]; alpha, theta [rad]."""

    a: Interval = Field(default_factory=lambda: [0.0, 0.5])
    alpha: Interval = Field(default_factory=lambda: [-PI / 2, PI / 2])
    d: Interval = Field(default_factory=lambda: [0.0, 0.5])
    theta: Interval = Field(default_factory=lambda: [-PI, PI])

    @field_validator("a", "d")
    @classmethod
    def _check(cls, v: list[float]) -> list[float]:
        return _check_range(v)

    @field_validator("alpha", "theta")
    @classmethod
    def _check_angles(cls, v: list[float]) -> list[float]:
        return _check_range(v, MAX_ANGLE_RAD)


PLANNERS = ("RRTConnect", "RRTstar", "PRM", "BITstar", "KPIECE1", "RRT", "PRMstar", "BKPIECE1")


class PlanningOptions(_Model):
    """How the motion between consecutive TSLs is planned (OMPL, joint space)."""

    planner: Literal[PLANNERS] = "RRTConnect"  # type: ignore[valid-type]
    time_budget_s: float = Field(default=5.0, gt=0, le=300, description="per segment [s]")
    acceleration_limit: float = Field(default=2.0, gt=0, le=1000, description="per joint [rad/s^2]")


class Margins(_Model):
    """Room asked beyond the limits: clearance >= safety_margin + ``clearance_m`` and every TSL
    error <= ``tolerance_fraction`` of its tolerance.  Preferred (the search goes on past a
    design that does the job without them, within its design counts) unless ``strict``, which
    makes them part of the clearance and reach checks."""

    clearance_m: float = Field(default=0.0, ge=0, le=1.0, description="extra clearance beyond safety_margin [m]")
    tolerance_fraction: float = Field(default=1.0, gt=0, le=1.0,
                                      description="largest TSL error as a fraction of its tolerance")
    strict: bool = Field(default=False, description="require the margins (else prefer them)")

    @field_validator("clearance_m", "tolerance_fraction")
    @classmethod
    def _check_finite(cls, v: float) -> float:
        if not math.isfinite(v):
            raise ValueError(f"must be finite, got {v}")
        return v


class BaseRegion(_Model):
    """Where the base may stand: each given axis of its position [m] (world) within its
    interval, its yaw [rad] (about the world z) within ``yaw``; roll and pitch stay
    ``base_pose``'s (the arm stands on a surface), as does every axis not given.
    ``base_pose`` must lie in the region: it is the synthesis's first guess."""

    x: Optional[Interval] = None
    y: Optional[Interval] = None
    z: Optional[Interval] = None
    yaw: Optional[Interval] = None

    @model_validator(mode="after")
    def _check(self) -> "BaseRegion":
        for k in ("x", "y", "z", "yaw"):
            v = getattr(self, k)
            if v is not None and not _finite(v, f"{k} bound", MAX_ANGLE_RAD if k == "yaw" else MAX_COORD_M)[0] < v[1]:
                raise ValueError(f"{k}: must be an interval [lo, hi] with lo < hi, got {v}")
        if all(getattr(self, k) is None for k in ("x", "y", "z", "yaw")):
            raise ValueError("x: give at least one of x, y, z, yaw")
        return self

    def free(self, pose: Pose) -> tuple[list[float], list[float]]:
        """(lo, hi) of the base's [x, y, z, yaw]: the intervals, base_pose's value where none."""
        now = [*pose.position, pose.rpy[2]]
        ivs = [self.x, self.y, self.z, self.yaw]
        return [v[0] if v else c for v, c in zip(ivs, now)], [v[1] if v else c for v, c in zip(ivs, now)]


class TaskSpec(_Model):
    """A design request.  See the README for every field."""

    name: Optional[str] = Field(default=None, max_length=MAX_NAME_LENGTH)
    description: Optional[str] = Field(default=None, max_length=5000)
    base_pose: Pose = Field(default_factory=Pose)
    base_region: Optional[BaseRegion] = Field(default=None, description=(
        "where the base may stand (a box and a yaw interval); the synthesis chooses the base pose in it with the "
        "DH parameters, and result.json's base_pose gives the choice. null: the base stands at base_pose"))
    task_locations: list[TaskLocation] = Field(default_factory=list, max_length=MAX_TASK_LOCATIONS)
    paths: list[ProcessPath] = Field(default_factory=list, max_length=MAX_PATHS, description=(
        "process paths the tool follows (CoBRA follow goals), each placed among the TSLs by its 'after'"))
    obstacles: list[Obstacle] = Field(default_factory=list, max_length=MAX_OBSTACLES)
    dof_candidates: list[int] = Field(default_factory=lambda: [2, 3, 4, 5, 6, 7, 8], min_length=1)
    bounds: Bounds = Field(default_factory=Bounds)
    link_width: float = Field(default=0.04, ge=MIN_TOLERANCE, le=1.0)
    safety_margin: float = Field(default=0.005, ge=0, le=1.0)
    position_tolerance: float = Field(default=0.01, ge=MIN_TOLERANCE, le=MAX_COORD_M)
    orientation_tolerance: float = Field(default=0.0175, ge=MIN_TOLERANCE, le=PI)
    payload_kg: float = Field(default=0.0, ge=0, le=1000.0)
    seed: int = Field(default=0, ge=0, le=2**32 - 1)
    max_starts: int = Field(default=64, ge=1, le=1000, description="multi-starts per DoF candidate")
    time_limit_s: float = Field(default=600.0, ge=0.01, le=86400.0, description="wall-time budget of the synthesis")
    catalog: Optional[dict] = Field(default=None, description="a custom module catalog (see GET /modules)")
    planning: PlanningOptions = Field(default_factory=PlanningOptions)
    margins: Optional[Margins] = Field(default=None, description="clearance and tolerance margins to prefer "
                                       "(or, with strict, require) beyond safety_margin and the tolerances")
    name_prefix: Optional[str] = Field(
        default=None, max_length=64, pattern=r"^(auto|[A-Za-z_][A-Za-z0-9_]*)$",
        description="a prefix of every joint and link name in robot.urdf, robot.srdf, paths.json and the MoveIt "
        "package, so that two arms can share a ROS scene; 'auto': the design's name as a ROS name plus '_'; "
        "null: no prefix")
    selection: Literal["mass", "energy"] = Field(
        default="mass", description="how the H/L sequence is chosen among those within the nominal torques: "
        "'mass' = least total mass, then least peak torque ratio; 'energy' = least work against gravity "
        "along the planned path, then least mass (the arm is re-planned when that changes the choice)")

    _fill_returns = model_validator(mode="before")(classmethod(lambda cls, data: fill_returns(data)))

    @property
    def return_sources(self) -> list[Optional[int]]:
        """Per TSL, the TSL whose joint values it repeats (the first of a chain of returns), or None."""
        return return_sources([t.returns_to for t in self.task_locations])

    @field_validator("link_width", "safety_margin", "position_tolerance", "orientation_tolerance",
                     "payload_kg", "time_limit_s")
    @classmethod
    def _check_finite(cls, v: float) -> float:
        if not math.isfinite(v):
            raise ValueError(f"must be finite, got {v}")
        return v

    @field_validator("catalog")
    @classmethod
    def _check_catalog(cls, v: Optional[dict]) -> Optional[dict]:
        if v and _depth(v) > MAX_NESTING:
            raise ValueError(f"nested deeper than {MAX_NESTING} levels")
        if v:
            try:
                load_catalog(v)
            except ValueError as e:
                raise ValueError(str(e).removeprefix("catalog.")) from None
        return v

    @field_validator("dof_candidates")
    @classmethod
    def _check_candidates(cls, v: list[int]) -> list[int]:
        if any(n < 1 for n in v):
            raise ValueError(f"every DoF candidate must be >= 1, got {v}")
        if any(n > MAX_DOF for n in v):
            raise ValueError(f"every DoF candidate must be <= {MAX_DOF}, got {v}")
        if any(b <= a for a, b in zip(v, v[1:])):
            raise ValueError(f"DoF candidates must be sorted and unique, got {v}")
        return v

    @model_validator(mode="after")
    def _check_dof_vs_catalog(self) -> "TaskSpec":
        cat = load_catalog(self.catalog)
        most = sum(int(a.epsilon) + 1 for a in cat.actuators.values())
        if max(self.dof_candidates) > most:
            raise ValueError(
                f"dof_candidates: at most {most} joints can be built from the catalog (each variant "
                f"carries at most epsilon + 1 modules of its kind in series), got {self.dof_candidates}")
        return self

    @model_validator(mode="after")
    def _check_base_in_region(self) -> "TaskSpec":
        if self.base_region is not None:
            lo, hi = self.base_region.free(self.base_pose)
            now = [*self.base_pose.position, self.base_pose.rpy[2]]
            bad = [k for k, a, v, b in zip(("x", "y", "z", "yaw"), lo, now, hi) if not a <= v <= b]
            if bad:
                raise ValueError(f"base_region: base_pose's {bad[0]} is outside the region; base_pose is the "
                                 "synthesis's first guess and must lie in it")
        return self

    @model_validator(mode="after")
    def _check_paths(self) -> "TaskSpec":
        if not self.task_locations and not self.paths:
            raise ValueError("task_locations: give at least one TSL or one path")
        N = len(self.task_locations)
        for i, p in enumerate(self.paths):
            if p.after is not None and p.after >= N:
                raise ValueError(f"paths.{i}.after: must be -1 or the index of a TSL (0..{N - 1}), got {p.after}")
        return self

    @model_validator(mode="after")
    def _check_size(self) -> "TaskSpec":
        rows = len(self.task_locations) + MAX_PATH_SAMPLES * len(self.paths)  # each path adds its samples
        pairs = rows * len(self.obstacles)
        if pairs > MAX_TSL_OBSTACLE_PAIRS:
            raise ValueError(
                f"obstacles: {len(self.task_locations)} task locations"
                + (f" + {MAX_PATH_SAMPLES} samples per path" if self.paths else "") + f" x {len(self.obstacles)} obstacles = "
                f"{pairs} exceeds {MAX_TSL_OBSTACLE_PAIRS}; merge obstacles into meshes")
        return self

    def tolerances(self) -> tuple[list[float], list[float]]:
        """Per-TSL (position [m], orientation [rad]) tolerances with defaults applied."""
        pt = [t.position_tolerance or self.position_tolerance for t in self.task_locations]
        ot = [t.orientation_tolerance or self.orientation_tolerance for t in self.task_locations]
        return pt, ot

