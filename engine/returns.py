"""TSLs that return to an earlier TSL's joint values (CoBRA's ``returnTo`` goal).

A TSL with ``returns_to: r`` is reached by the very joint values of TSL r: the arm comes
back to the state it had there (in CoBRA, ``returnTo`` with ``returnToGoal``; without it,
the state the solution started in, which is TSL 0's: the motion starts there).  It takes
TSL r's pose and tolerances (:func:`fill_returns`, before the spec's fields are read), so
every stage that checks a TSL checks it as it checks r; the planning stage gives it TSL r's
joint values (:func:`tie_returns`) and plans the move into it within the joint limits, so
that it ends at those values exactly and not a whole turn away.
"""
from __future__ import annotations

from typing import Any, Optional, Sequence

import numpy as np

#: the fields a returning TSL takes from the TSL it returns to
POSE_FIELDS = ("position", "orientation_rpy", "position_tolerance", "orientation_tolerance", "tolerance",
               "position_intervals", "tool_axis")


def fill_returns(data: Any) -> Any:
    """The raw spec ``data`` with each returning TSL's pose and tolerances copied from the
    TSL it returns to (raw input, before validation; anything malformed is left for the
    field checks).  ValueError naming the field for an index that is not an earlier TSL, or
    a pose field given with another value than that TSL's."""
    tsls = data.get("task_locations") if isinstance(data, dict) else None
    if not isinstance(tsls, list) or not any(isinstance(t, dict) and t.get("returns_to") is not None for t in tsls):
        return data
    tsls = [dict(t) if isinstance(t, dict) else t for t in tsls]
    for k, t in enumerate(tsls):
        r = t.get("returns_to") if isinstance(t, dict) else None
        if r is None or isinstance(r, bool) or not isinstance(r, int):
            continue
        if not 0 <= r < k:
            raise ValueError(f"task_locations.{k}.returns_to: must be the index of an earlier TSL "
                             f"(0..{k - 1}), got {r}" if k else
                             f"task_locations.{k}.returns_to: the first TSL has no earlier TSL to return to")
        src = tsls[r]
        if not isinstance(src, dict):
            continue
        for key in POSE_FIELDS:
            if key in t and t[key] is not None and t[key] != src.get(key):
                raise ValueError(f"task_locations.{k}.{key}: a TSL with returns_to takes TSL {r}'s pose and "
                                 f"tolerances; leave {key} out or give TSL {r}'s value")
            if src.get(key) is not None:
                t[key] = src[key]
    return {**data, "task_locations": tsls}


def return_sources(returns_to: Sequence[Optional[int]]) -> list[Optional[int]]:
    """Per TSL, the first TSL of its chain of returns (whose joint values it repeats), or None."""
    root: list[Optional[int]] = []
    for r in returns_to:
        root.append(None if r is None else (root[r] if root[r] is not None else r))
    return root


def tie_returns(joint_values: np.ndarray, sources: Sequence[Optional[int]]) -> np.ndarray:
    """joint_values (N, n) [rad] with each returning TSL's row replaced by its source's."""
    Q = np.array(joint_values, dtype=float)
    for j, r in enumerate(sources):
        if r is not None:
            Q[j] = Q[r]
    return Q
