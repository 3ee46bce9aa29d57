"""The documented limits of the task and catalog models, and how their validation errors
are reported (one line per problem, naming the field).

Shared by :mod:`engine.spec` and :mod:`engine.modules.catalog`, which import it and not each other's
internals (the spec validates its custom catalog with the catalog model).
"""
from __future__ import annotations

import math
import re
from typing import Sequence

from pydantic import ValidationError

MAX_TASK_LOCATIONS = 50
MAX_OBSTACLES = 200
MAX_MESH_VERTICES = 50_000
MAX_MESH_FACES = 100_000
MAX_DOF = 12
MAX_PATH_SAMPLES = 8  # poses of a process path the synthesis sees (engine/path_layout.py)
MAX_TSL_OBSTACLE_PAIRS = 2000  # len(task_locations) * len(obstacles): bounds the constraint count
#: physical ranges, checked at the door so the engine never sees an absurd finite number
MAX_COORD_M = 1000.0  # |coordinate|, size, DH length bound [m]
MAX_ANGLE_RAD = 4 * math.pi  # |angle| (rpy, DH angle bounds) [rad]
MIN_TOLERANCE = 1e-6  # smallest position [m] / orientation [rad] tolerance, and smallest size [m]
MAX_NAME_LENGTH = 200  # obstacle and spec names [characters]
MAX_NESTING = 16  # depth of a custom catalog's objects and lists


_NAMED = re.compile(r"^Value error, ([A-Za-z_]\w*(?:\.\w+)*): (.*)$", re.S)  # "field: " or "a.3.b: "


def error_field(loc: Sequence, msg: str) -> tuple[str, str]:
    """(dotted field path, message) of one pydantic error.

    A model-level check (``model_validator``) has the model's own location; its message
    starts with the field it is about ("dof_candidates: ...", "faces: ..."), which is
    appended to the path, so every error names a field.
    """
    parts = [str(p) for p in loc]
    named = _NAMED.match(msg)
    if named:
        parts.append(named.group(1))
        msg = named.group(2)
    return ".".join(parts) or "(body)", msg


def format_validation_error(err: ValidationError) -> str:
    """One line per problem, each naming the field by its dotted path."""
    return "\n".join(": ".join(error_field(e["loc"], e["msg"])) for e in err.errors())
