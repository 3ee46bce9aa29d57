"""Joint-space motion planning with OMPL and the FCL state validator.

One query plans from a start to a goal configuration in a ``RealVectorStateSpace``
bounded by the joint limits.  OMPL checks motions at a joint-space resolution of
``max_step`` (L2 norm, so no joint moves more than ``max_step`` between checks); the
simplified path is then re-checked densely, every joint step <= ``max_step`` (1 deg by
default), with the batched validator before it is accepted.  Start and goal validity
are checked first, so a query whose goal is in collision ends at once with a reason
naming the obstacle.  Failure is a result, never an exception.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Optional

import numpy as np
from ompl import base as ob
from ompl import geometric as og
from ompl import util as ou

from worker.validity import StateValidator

DEFAULT_PLANNER = "RRTConnect"
MAX_STEP = math.radians(1.0)  # [rad] dense check: largest joint step between checked states
_PLANNER_NAMES = ("RRTConnect", "RRTstar", "PRM", "BITstar", "KPIECE1", "RRT", "PRMstar", "BKPIECE1")
SOLVE_SHARE = 0.8  # share of the time budget for the planner; the rest simplifies
PLANNERS = {name: getattr(og, name) for name in _PLANNER_NAMES if hasattr(og, name)}

ou.setLogLevel(ou.LOG_WARN)


@dataclass
class PlanResult:
    """Outcome of :func:`plan`.

    ok : a collision-free path was found and passed the dense re-check.
    reason : why not (None when ok).
    path : (K, n) [rad] waypoints from start to goal (K = 1 when start == goal;
        empty (0, n) when not ok).
    planner : planner name; planning_seconds : wall time [s];
    length_rad : joint-space (L2) path length [rad]; states_checked : validity checks.
    """

    ok: bool
    reason: Optional[str]
    path: np.ndarray
    planner: str
    planning_seconds: float
    length_rad: float = 0.0
    states_checked: int = 0
    status: str = field(default="")


def path_length(path: np.ndarray) -> float:
    """Joint-space length [rad] of waypoints (K, n): sum of L2 norms of the steps."""
    return float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum()) if len(path) > 1 else 0.0


def densify(path: np.ndarray, max_step: float = MAX_STEP) -> np.ndarray:
    """Waypoints (K, n) -> states (M, n) on the same polyline, every joint step <= max_step."""
    out = [path[:1]]
    for a, b in zip(path[:-1], path[1:]):
        k = max(1, math.ceil(float(np.max(np.abs(b - a))) / max_step))
        s = np.arange(1, k + 1)[:, None] / k
        out.append(a + s * (b - a))
    return np.vstack(out)


def _check_query(validator: StateValidator, q: np.ndarray, lower, upper, what: str) -> Optional[str]:
    """Reason why the start/goal ``q`` is unusable, or None."""
    if q.shape != lower.shape:
        raise ValueError(f"{what} must have shape {lower.shape}, got {q.shape}")
    out = np.flatnonzero((q < lower - 1e-9) | (q > upper + 1e-9))
    if len(out):
        j = int(out[0])
        return (f"{what} configuration outside the joint limits: joint {j + 1} = {q[j]:.4f} rad "
                f"not in [{lower[j]:.4f}, {upper[j]:.4f}]")
    if not validator.is_valid(q):
        return f"{what} configuration in collision: {validator.clearance(q).describe(validator.margin)}"
    return None


def _setup(validator: StateValidator, lower, upper, planner: str, max_step: float):
    n = len(lower)
    space = ob.RealVectorStateSpace(n)
    bounds = ob.RealVectorBounds(n)
    for j in range(n):
        bounds.setLow(j, float(lower[j]))
        bounds.setHigh(j, float(upper[j]))
    space.setBounds(bounds)
    si = ob.SpaceInformation(space)
    si.setStateValidityChecker(lambda s: validator.is_valid([s[j] for j in range(n)]))
    si.setStateValidityCheckingResolution(min(1.0, max_step / max(space.getMaximumExtent(), 1e-12)))
    si.setup()
    ss = og.SimpleSetup(si)
    ss.setPlanner(PLANNERS[planner](si))
    return space, ss


def _state(space, q: np.ndarray):
    s = space.allocState()
    for j, v in enumerate(q):
        s[j] = float(v)
    return s


def seed_ompl(seed: int) -> None:
    """Re-seed OMPL's random numbers (process-wide) so a query can be repeated.

    OMPL logs an error when re-seeding after sampling started; re-seeding still resets
    its seed generator, so the message is silenced.
    """
    level = ou.getLogLevel()
    ou.setLogLevel(ou.LOG_NONE)
    ou.RNG.setSeed(int(seed) % (2**32 - 1) + 1)  # OMPL wants a positive seed
    ou.setLogLevel(level)


def plan(validator: StateValidator, q_start: np.ndarray, q_goal: np.ndarray, limits: np.ndarray,
         planner: str = DEFAULT_PLANNER, time_budget_s: float = 5.0,
         max_step: float = MAX_STEP, seed: Optional[int] = None) -> PlanResult:
    """Plan a collision-free joint-space path from ``q_start`` to ``q_goal``.

    q_start, q_goal : (n,) [rad].  limits : (n, 2) [rad] joint limits.
    planner : one of :data:`PLANNERS`.  time_budget_s [s] bounds the whole query
    (planning, simplification and the dense re-check).  max_step [rad] is the largest
    joint step between checked states.  seed : re-seed OMPL first (see :func:`seed_ompl`);
    a planner that ends on its first exact solution then repeats its path.
    """
    t0 = time.perf_counter()
    if planner not in PLANNERS:
        raise ValueError(f"planner must be one of {sorted(PLANNERS)}, got {planner!r}")
    lim = np.asarray(limits, dtype=float)
    qs, qg = (np.asarray(q, dtype=float) for q in (q_start, q_goal))
    if lim.ndim != 2 or lim.shape[1] != 2:
        raise ValueError(f"limits must have shape (n, 2), got {lim.shape}")
    lower, upper = lim[:, 0], lim[:, 1]
    checks0 = validator.checks

    def result(ok, reason, path, status):
        path = np.asarray(path, dtype=float).reshape(-1, len(lower))
        return PlanResult(ok, reason, path, planner, time.perf_counter() - t0, path_length(path),
                          validator.checks - checks0, status)

    for q, what in ((qs, "start"), (qg, "goal")):
        reason = _check_query(validator, q, lower, upper, what)
        if reason:
            return result(False, reason, [], "INVALID_" + what.upper())
    if np.allclose(qs, qg, rtol=0.0, atol=1e-12):
        return result(True, None, qs[None], "EXACT_SOLUTION")
    if seed is not None:
        seed_ompl(seed)
    space, ss = _setup(validator, lower, upper, planner, max_step)
    ss.setStartAndGoalStates(_state(space, qs), _state(space, qg))
    # the planner gets most of the budget, simplification the rest (0 would mean "no limit")
    status = ss.solve(max(SOLVE_SHARE * (time_budget_s - (time.perf_counter() - t0)), 1e-3))
    name = status.asString() if hasattr(status, "asString") else str(status)
    if not ss.haveExactSolutionPath():
        return result(False, f"{planner} found no path within the {time_budget_s:g} s budget ({name})", [], name)
    ss.simplifySolution(max(time_budget_s - (time.perf_counter() - t0), 1e-3))
    gp = ss.getSolutionPath()
    n = len(lower)
    path = np.array([[gp.getState(i)[j] for j in range(n)] for i in range(gp.getStateCount())])
    path[0], path[-1] = qs, qg  # exact endpoints (OMPL copies them, this removes float noise)
    bad = validator.first_invalid(densify(path, max_step))
    if bad >= 0:
        return result(False, f"dense re-check (joint step <= {math.degrees(max_step):.2g} deg) found a "
                      f"colliding state on the {planner} path", [], "DENSE_CHECK_FAILED")
    return result(True, None, path, name)
