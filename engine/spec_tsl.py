"""The task spec's TSL models (a task location and its tolerances) and the shared field checks.

Pure pydantic; :mod:`engine.spec` re-exports everything here (import from there).  Units are SI,
Euler angles URDF rpy.
"""
from __future__ import annotations

import math
from typing import Annotated, Literal, Optional

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from modsynth.engine.limits import MAX_ANGLE_RAD, MAX_COORD_M, MIN_TOLERANCE
from modsynth.engine.projections import FRAMES, PROJECTIONS, RANGE

PI = math.pi


def _finite(values: list[float], what: str, limit: float = MAX_COORD_M) -> list[float]:
    """``values`` unchanged if each is finite with ``|v| <= limit``, else ValueError."""
    for v in values:
        if not math.isfinite(v):
            raise ValueError(f"{what} must be finite, got {v}")
        if abs(v) > limit:
            raise ValueError(f"{what} must be within +-{limit:g}, got {v:g}")
    return values


def _angles(values: Optional[list[float]]) -> Optional[list[float]]:
    return None if values is None else _finite(values, "angle [rad]", MAX_ANGLE_RAD)


def _coordinates(values: list[float]) -> list[float]:
    """A position [m] (3,), finite and within +-``MAX_COORD_M`` (shared by poses and TSLs)."""
    return _finite(values, "coordinate [m]")


Vec3 = Annotated[list[float], Field(min_length=3, max_length=3)]


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, strict=True)  # "0.3" or true is not a number


class Pose(_Model):
    """A rigid placement: ``position`` [m] (3,), ``rpy`` [rad] (3,)."""

    position: Vec3 = Field(default_factory=lambda: [0.0, 0.0, 0.0])
    rpy: Vec3 = Field(default_factory=lambda: [0.0, 0.0, 0.0])

    _check_finite = field_validator("position")(_coordinates)
    _check_rpy = field_validator("rpy")(_angles)


Interval = Annotated[list[float], Field(min_length=2, max_length=2)]


class PositionIntervals(_Model):
    """Per-axis position intervals [lo, hi] [m] of the tool position minus the TSL position,
    in the tolerance frame (CoBRA's x/y/z tolerance projections).  A missing axis is free.
    ``frame_rpy`` (URDF rpy, world) orients the frame; default: the TSL's goal frame
    (``orientation_rpy``; world axes for a position-only TSL)."""

    x: Optional[Interval] = None
    y: Optional[Interval] = None
    z: Optional[Interval] = None
    frame_rpy: Optional[Vec3] = None

    @field_validator("x", "y", "z")
    @classmethod
    def _check_interval(cls, v: Optional[list[float]]) -> Optional[list[float]]:
        if v is not None and (_finite(v, "interval [m]")[0] >= v[1]):
            raise ValueError(f"must be an interval [lo, hi] with lo < hi, got {v}")
        return v

    _check_rpy = field_validator("frame_rpy")(_angles)

    @model_validator(mode="after")
    def _check_some_axis(self) -> "PositionIntervals":
        if self.x is None and self.y is None and self.z is None:
            raise ValueError("x: give at least one of x, y, z")
        return self


class ToolAxis(_Model):
    """The tool's z axis within ``angle`` [rad] of ``direction`` (world, any length > 0;
    default: the goal frame's z axis), the roll about it free (in CoBRA: N_x = N_y =
    [0, 0] with N_z and Theta_R free)."""

    angle: float = Field(ge=MIN_TOLERANCE, le=PI)
    direction: Optional[Vec3] = None

    @field_validator("direction")
    @classmethod
    def _check_direction(cls, v: Optional[list[float]]) -> Optional[list[float]]:
        if v is not None and math.hypot(*_finite(v, "direction")) < 1e-9:
            raise ValueError(f"must be a finite non-zero vector, got {v}")
        return v


class ToleranceBound(_Model):
    """One bound of a TSL's tolerance, as CoBRA's: a ``projection`` of the tool pose relative to
    the nominal (the TSL's position and ``orientation_rpy``), within ``interval`` [lo, hi]
    (m or rad, inclusive, lo < hi), in ``frame`` "nominal" or "world" (see
    :mod:`engine.projections` for each projection's definition, Timor's)."""

    projection: Literal[PROJECTIONS]  # type: ignore[valid-type]
    interval: Interval
    frame: Literal[FRAMES] = "nominal"  # type: ignore[valid-type]

    @model_validator(mode="after")
    def _check_interval(self) -> "ToleranceBound":
        lo, hi = _finite(self.interval, "interval", MAX_COORD_M)
        a, b = RANGE[self.projection]
        if not lo < hi:
            raise ValueError(f"interval: must be [lo, hi] with lo < hi (no arm meets an exact value), got {self.interval}")
        if lo < a - 1e-8 or hi > b + 1e-8:
            raise ValueError(f"interval: {self.projection} takes values in [{a:g}, {b:g}], got {self.interval}")
        return self


class TolerancedPose(_Model):
    """A tool pose with its tolerances (a TSL's, or one pose of a process path's): a tool
    position, optionally a full orientation, and tolerances.

    Default tolerance: a sphere (``position_tolerance``) and a geodesic angle
    (``orientation_tolerance``).  ``position_intervals`` replaces the sphere and
    ``tool_axis`` the full orientation; ``tolerance`` (CoBRA's bounds) replaces them all
    (see :mod:`engine.tolerance`)."""

    position: Vec3
    orientation_rpy: Optional[Vec3] = None
    position_tolerance: Optional[float] = Field(default=None, ge=MIN_TOLERANCE, le=MAX_COORD_M)
    orientation_tolerance: Optional[float] = Field(default=None, ge=MIN_TOLERANCE, le=PI)
    position_intervals: Optional[PositionIntervals] = None
    tool_axis: Optional[ToolAxis] = None
    tolerance: Optional[list[ToleranceBound]] = Field(default=None, min_length=1, max_length=12, description=(
        "the TSL's tolerance as CoBRA's list of bounds, all of which must hold (replaces position_tolerance, "
        "orientation_tolerance, position_intervals and tool_axis; orientation_rpy is then the nominal frame, "
        "and the orientation is bounded only by the rotation projections listed)"))
    @model_validator(mode="after")
    def _check_tolerance_kinds(self) -> "TolerancedPose":
        if self.tolerance is not None:
            other = next((f for f in ("position_tolerance", "orientation_tolerance", "position_intervals", "tool_axis")
                          if getattr(self, f) is not None), None)
            if other:
                raise ValueError(f"tolerance: give either tolerance (a list of bounds) or {other}")
        if self.position_intervals is not None and self.position_tolerance is not None:
            raise ValueError("position_intervals: give either position_tolerance or position_intervals")
        if self.tool_axis is not None:
            if self.orientation_tolerance is not None:
                raise ValueError("tool_axis: give either orientation_tolerance or tool_axis")
            if self.tool_axis.direction is None and self.orientation_rpy is None:
                raise ValueError("tool_axis: needs a direction or the TSL's orientation_rpy")
        return self

    _check_finite = field_validator("position")(_coordinates)
    _check_rpy = field_validator("orientation_rpy")(_angles)

    @field_validator("position_tolerance", "orientation_tolerance")
    @classmethod
    def _check_tol(cls, v: Optional[float]) -> Optional[float]:
        if v is not None and not math.isfinite(v):
            raise ValueError(f"must be finite, got {v}")
        return v


class TaskLocation(TolerancedPose):
    """One TSL: a :class:`TolerancedPose` the tool must reach, with a dwell and an optional return."""

    dwell_s: float = Field(default=0.0, ge=0, le=3600.0, allow_inf_nan=False,
                           description="time [s] the arm rests at this TSL before moving on (a CoBRA pause)")
    returns_to: Optional[int] = Field(default=None, ge=0, description=(
        "the index of an earlier TSL whose joint values this TSL repeats (CoBRA returnTo): it takes that TSL's "
        "pose and tolerances, which may be left out, and the move into it ends at that TSL's joint values"))
