"""Independent references for the planning tests, on top of :mod:`tests.independent`.

Own DH FK (``tests.known_arm.chain``), own link boxes and own FCL objects, so the tests
never re-use the validity/planning code they check.
"""
from __future__ import annotations

import numpy as np

from tests.independent import base_T, link_boxes, obstacles, signed_distance
from tests.known_arm import chain


def dh_frames(dh: np.ndarray, q: np.ndarray, base: np.ndarray) -> np.ndarray:
    """Frames (n + 1, 4, 4) of one configuration after ``base``."""
    return np.array([base @ T for T in chain(dh, q)])


def base_pose(spec) -> np.ndarray:
    """Base transform (4, 4) of a TaskSpec."""
    return base_T(spec.model_dump())


def obstacle_objects(spec) -> list:
    """FCL objects of a TaskSpec's obstacles."""
    return obstacles(spec.model_dump())


def clearances(dh, q, base, width, obstacle_objs) -> tuple[float, float]:
    """(min obstacle clearance, min self clearance) [m], signed, of one configuration."""
    boxes = link_boxes(np.asarray(dh, dtype=float), q, width, base)
    obst = min((signed_distance(b, o) for _, b in boxes for o in obstacle_objs), default=np.inf)
    selfc = min((signed_distance(boxes[i][1], boxes[j][1]) for i in range(len(boxes))
                 for j in range(i + 2, len(boxes))), default=np.inf)
    return obst, selfc
