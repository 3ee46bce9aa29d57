"""Warnings about a valid spec that may not say what its author meant."""
from __future__ import annotations

import math
from typing import Optional

from modsynth.engine.spec import TaskSpec


def degrees_warning(spec: TaskSpec) -> Optional[str]:
    """A warning when every angle the spec gives (rpy of the base, the TSLs, their tolerance
    frames and the obstacles) looks like degrees: each a whole number, and one past pi.  Angles
    are radians; degrees past 4 pi are refused by the range checks, smaller ones would pass
    unnoticed.  None when the angles look like radians (or there are none but zeros)."""
    given = [("base_pose.rpy", spec.base_pose.rpy)]
    for k, t in enumerate(spec.task_locations):
        given.append((f"task_locations.{k}.orientation_rpy", t.orientation_rpy or []))
        if t.position_intervals is not None:
            given.append((f"task_locations.{k}.position_intervals.frame_rpy", t.position_intervals.frame_rpy or []))
    given += [(f"obstacles.{k}.rpy", getattr(o, "rpy", None) or []) for k, o in enumerate(spec.obstacles)]
    angles = [(abs(v), field) for field, values in given for v in values if v != 0]
    if not angles or any(abs(v - round(v)) > 1e-9 for v, _ in angles):
        return None
    largest, field = max(angles)
    if largest <= math.pi:
        return None
    return (f"every angle of the spec is a whole number and {field} has {largest:g}: degrees? Angles are radians "
            f"(URDF rpy), e.g. 90 degrees = {math.pi / 2:.4f}")
