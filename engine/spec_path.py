"""The task spec's process paths: a prescribed tool path, followed in order under a constant
process wrench (CoBRA's ``follow`` goal).

Pure pydantic; :mod:`engine.spec` re-exports everything here (import from there).  Units are
SI (m, rad, N, N m, s), Euler angles URDF rpy.
"""
from __future__ import annotations

import math
from typing import Optional

from pydantic import Field, field_validator, model_validator

from modsynth.engine.limits import MAX_NAME_LENGTH
from modsynth.engine.spec_tsl import TolerancedPose, Vec3, _finite, _Model

MAX_PATHS = 16
MAX_PATH_POSES = 5000  # per path
MAX_WRENCH = 1e5  # |force| [N], |torque| [N m] per component
MAX_SPEED = 10.0  # [m/s]


class Wrench(_Model):
    """A constant external wrench on the tool, in the world frame, acting on the arm (as
    CoBRA's ``externalForce`` / ``externalTorque`` and pinocchio's RNEA ``f_ext``): the
    joints hold ``tau = g(q) - J(q)^T [force; torque]``."""

    force: Vec3 = Field(default_factory=lambda: [0.0, 0.0, 0.0], description="[N] at the tool point, world frame")
    torque: Vec3 = Field(default_factory=lambda: [0.0, 0.0, 0.0], description="[N m] world frame")

    @field_validator("force", "torque")
    @classmethod
    def _check(cls, v: list[float]) -> list[float]:
        return _finite(v, "wrench component", MAX_WRENCH)


class ProcessPath(_Model):
    """A path the tool follows: ``poses`` in order, each met within its tolerances, by
    joint values that change continuously (no jump between branches of the IK, no wrap
    through a joint limit), under ``wrench``, at ``speed`` or at the ``times`` given."""

    name: Optional[str] = Field(default=None, max_length=MAX_NAME_LENGTH)
    poses: list[TolerancedPose] = Field(min_length=2, max_length=MAX_PATH_POSES, description=(
        "the tool poses in order (position [m], optional orientation_rpy [rad] and the TSL tolerance fields; "
        "the spec's position_tolerance and orientation_tolerance where a pose gives none)"))
    after: Optional[int] = Field(default=None, ge=-1, description=(
        "the index of the TSL after which the path is followed (-1: before the first TSL; null: after the last "
        "TSL and any earlier path); paths with the same place follow one another in list order"))
    wrench: Optional[Wrench] = Field(default=None, description="the process wrench while the path is followed")
    speed: Optional[float] = Field(default=None, gt=0, le=MAX_SPEED, description=(
        "tool speed along the path [m/s] (lowered where a joint's velocity or acceleration limit needs it); "
        "null with no times: the fastest timing within the joint limits"))
    times: Optional[list[float]] = Field(default=None, description=(
        "per pose, the time [s] from the path's start at which the tool is there (CoBRA's t): 0 first, "
        "non-decreasing"))

    @model_validator(mode="after")
    def _check(self) -> "ProcessPath":
        if self.times is not None:
            if self.speed is not None:
                raise ValueError("times: give either speed or times")
            if len(self.times) != len(self.poses):
                raise ValueError(f"times: one time per pose ({len(self.poses)}), got {len(self.times)}")
            if not all(math.isfinite(t) for t in self.times) or self.times[0] != 0.0:
                raise ValueError("times: must be finite and start at 0")
            if any(b < a for a, b in zip(self.times, self.times[1:])):
                raise ValueError("times: must not decrease")
            if self.times[-1] <= 0.0:
                raise ValueError("times: the last time must be > 0")
        return self

    def wrench_vector(self) -> list[float]:
        """[fx, fy, fz, tx, ty, tz] (6,) [N, N m], zeros without a wrench."""
        w = self.wrench
        return [0.0] * 6 if w is None else [*w.force, *w.torque]
