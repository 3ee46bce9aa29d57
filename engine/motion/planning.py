"""Joint-space motion planning with OMPL and the FCL state validator.

One query plans from a start to a goal configuration in a ``RealVectorStateSpace``
bounded by the joint limits.  OMPL checks motions with :class:`DenseMotionValidator`:
the states of :func:`densify`, every joint step <= ``max_step`` (1 deg by default),
checked as one batch -- the same states the timed path is made of.  The simplified
path is re-checked densely the same way before it is accepted.  Start and goal validity
are checked first, so a query whose goal is in collision ends at once with a reason
naming the obstacle.  Failure is a result, never an exception.

A query's budget is work, not wall time: ``time_budget_s`` buys
``time_budget_s * STATES_PER_S`` state checks (the planner's and the simplifier's, counted
as they are asked for), so a given query and seed plan the same path on a quiet or a
loaded machine.  :data:`STATES_PER_S` is this project's nominal rate (the compiled
check of :mod:`engine.motion.validity_pin` runs 25,000-55,000 states a second on one
core of the development machine).  The wall clock is the backstop: a query stops at
``WALL_SLACK * time_budget_s`` seconds whatever it has done (a scene whose states are
slow to check, a machine far slower than nominal).
"""
from __future__ import annotations

import math
import time
from collections import deque
from dataclasses import dataclass, field
from functools import lru_cache
from itertools import product
from typing import Optional

import numpy as np
from ompl import base as ob
from ompl import geometric as og
from ompl import util as ou

from modsynth.engine.spec import PLANNERS as PLANNER_NAMES
from modsynth.engine.timelimit import shielded
from modsynth.engine.motion.validity import StateValidator

DEFAULT_PLANNER = "RRTConnect"
MAX_STEP = math.radians(1.0)  # [rad] dense check: largest joint step between checked states
SOLVE_SHARE = 0.8  # share of the budget for the planner; the rest simplifies
WRAP_FIRST_SHARE = 0.1  # with continuous joints: share of the budget for planning within the limits
# (0.4 before: a within-limits attempt that fails spends it all; the paper case 4.2 -> 1.5 s)
STATES_PER_S = 50_000  # state checks a second of planning budget buys (module doc)
WALL_SLACK = 4.0  # a query stops at this many times its budget in wall-clock seconds
PLANNERS = {name: getattr(og, name) for name in PLANNER_NAMES if hasattr(og, name)}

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
    status : OMPL's status name (or INVALID_START / INVALID_GOAL / DENSE_CHECK_FAILED).
    wrapped : joints (0-based) whose path ends a whole turn away from the goal value.
    """

    ok: bool
    reason: Optional[str]
    path: np.ndarray
    planner: str
    planning_seconds: float
    length_rad: float = 0.0
    states_checked: int = 0
    status: str = field(default="")
    wrapped: list = field(default_factory=list)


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


@dataclass
class Work:
    """The work of one query: ``states`` checked so far by the planner and the simplifier,
    and the wall-clock backstop ``wall`` (a ``time.perf_counter()`` value).

    While the planner runs, :meth:`add` ends it through ``ptc`` (OMPL's own timed
    termination condition, told to terminate) once ``stop`` states are reached: the
    condition is never a Python callable, which a planner's second thread (PRM's) would
    call without the interpreter lock and deadlock."""

    wall: float
    states: int = 0
    stop: float = math.inf
    ptc: object = None

    def add(self, k: int) -> None:
        """Count ``k`` more states checked."""
        self.states += k
        if self.ptc is not None and self.states >= self.stop:
            self.ptc.terminate()

    def spent(self, until: float) -> bool:
        """Whether the states reached ``until`` or the wall clock its backstop."""
        return self.states >= until or time.perf_counter() >= self.wall


class DenseMotionValidator(ob.MotionValidator):
    """OMPL motion check by the same dense states as the final re-check and the timed path.

    A motion s1 -> s2 is valid when s2 and every state of :func:`densify` between them
    (joint steps <= ``max_step``) are valid; s1 is valid by OMPL's convention.  The
    states go to the validator as one batch (one forward-kinematics call), checked
    midpoints first.
    """

    def __init__(self, si, validator: StateValidator, n: int, max_step: float, work: Optional[Work] = None):
        super().__init__(si)
        self.validator, self.n, self.max_step = validator, n, max_step
        self.work = Work(math.inf) if work is None else work

    def checkMotion(self, s1, s2) -> bool:  # noqa: N802 (OMPL's name)
        a = np.array([s1[j] for j in range(self.n)])
        b = np.array([s2[j] for j in range(self.n)])
        self.work.add(1)
        if not self.validator.is_valid(b):
            return False
        dense = densify(np.stack([a, b]), self.max_step)[1:-1]
        if len(dense) == 0:
            return True
        bad = self.validator.first_invalid(dense[_bisection_order(len(dense))])
        self.work.add(len(dense) if bad < 0 else bad + 1)
        return bad < 0


def any_invalid(validator: StateValidator, states: np.ndarray) -> bool:
    """Whether some state of ``states`` (M, n) [rad] is invalid: the same answer as a check
    in order, found sooner where a motion is blocked (midpoints first, as OMPL's motion
    validator; a blocked shortcut is blocked somewhere inside it, seldom at its ends)."""
    states = np.atleast_2d(np.asarray(states, dtype=float))
    return len(states) > 0 and validator.first_invalid(states[_bisection_order(len(states))]) >= 0


@lru_cache(maxsize=4096)
def _bisection_order(k: int) -> np.ndarray:
    """Indices 0..k-1, midpoints first (as OMPL's motion validator): collisions show early."""
    order, queue = [], deque([(0, k - 1)])
    while queue:
        lo, hi = queue.popleft()
        if lo <= hi:
            mid = (lo + hi) // 2
            order.append(mid)
            queue.extend(((lo, mid - 1), (mid + 1, hi)))
    return np.array(order, dtype=int)


def _setup(validator: StateValidator, lower, upper, planner: str, max_step: float, work: Work):
    n = len(lower)
    space = ob.RealVectorStateSpace(n)
    bounds = ob.RealVectorBounds(n)
    for j in range(n):
        bounds.setLow(j, float(lower[j]))
        bounds.setHigh(j, float(upper[j]))
    space.setBounds(bounds)
    si = ob.SpaceInformation(space)

    def valid(s) -> bool:
        work.add(1)
        return validator.is_valid([s[j] for j in range(n)])

    si.setStateValidityChecker(valid)
    si.setStateValidityCheckingResolution(min(1.0, max_step / max(space.getMaximumExtent(), 1e-12)))
    mv = DenseMotionValidator(si, validator, n, max_step, work)
    si.setMotionValidator(mv)
    si.setup()
    ss = og.SimpleSetup(si)
    ss.setPlanner(PLANNERS[planner](si))
    ss._keep = (mv, valid)  # the Python validators must outlive the planning
    return space, ss


def _state(space, q: np.ndarray):
    s = space.allocState()
    for j, v in enumerate(q):
        s[j] = float(v)
    return s


def _simplify(si, path, work: Work, until: float, steps: int = 4, patience: int = 6) -> None:
    """Shorten ``path`` in place with OMPL's PathSimplifier in small bounded rounds.

    OMPL's own ``simplify`` finishes its current pass past the time limit (each pass
    checks many motions at 1 deg); here each round tries ``steps`` vertex reductions
    and partial shortcuts, and stops when ``work`` reaches ``until`` states (or its wall
    backstop) or after ``patience`` rounds without a change.
    """
    ps = og.PathSimplifier(si)
    idle = 0
    while idle < patience and not work.spent(until):
        changed = ps.reduceVertices(path, steps)
        if not work.spent(until):
            changed = ps.partialShortcutPath(path, steps) or changed
        idle = 0 if changed else idle + 1


def seed_ompl(seed: int) -> None:
    """Re-seed OMPL's random numbers (process-wide) so a query can be repeated.

    OMPL logs an error when re-seeding after sampling started; re-seeding still resets
    its seed generator, so the message is silenced.
    """
    level = ou.getLogLevel()
    ou.setLogLevel(ou.LOG_NONE)
    ou.RNG.setSeed(int(seed) % (2**32 - 1) + 1)  # OMPL wants a positive seed
    ou.setLogLevel(level)


def _solve(validator: StateValidator, qs: np.ndarray, goals: list, lower, upper, planner: str,
           work: Work, until: float, max_step: float):
    """One OMPL query to any of ``goals`` until ``work`` reaches ``until`` states (the
    planner :data:`SOLVE_SHARE` of what is left, the simplifier the rest); returns
    (path (K, n) or None, OMPL status name).

    No work left: no query ("Timeout"), so a budget is a budget."""
    left = SOLVE_SHARE * (until - work.states)
    if work.spent(until) or left <= 0:
        return None, "Timeout"
    space, ss = _setup(validator, lower, upper, planner, max_step, work)
    ss.setStartState(_state(space, qs))
    goal = ob.GoalStates(ss.getSpaceInformation())
    for g in goals:
        goal.addState(_state(space, g))
    ss.setGoal(goal)
    # the planner gets most of the work, simplification the rest
    work.stop = work.states + left
    work.ptc = ob.timedPlannerTerminationCondition(max(work.wall - time.perf_counter(), 1e-6))
    try:
        with shielded():  # OMPL calls the validity checker: no exception may unwind it
            status = ss.solve(work.ptc)
    finally:
        work.ptc, work.stop = None, math.inf
    name = status.asString() if hasattr(status, "asString") else str(status)
    if not ss.haveExactSolutionPath():
        return None, name
    gp = ss.getSolutionPath()
    with shielded():
        _simplify(ss.getSpaceInformation(), gp, work, until)
    n = len(lower)
    path = np.array([[gp.getState(i)[j] for j in range(n)] for i in range(gp.getStateCount())])
    end = min(goals, key=lambda g: float(np.abs(path[-1] - g).max()))
    path[0], path[-1] = qs, end  # exact endpoints (OMPL copies them; this removes float noise)
    return path, name


def _direct_line(validator: StateValidator, qs: np.ndarray, goals: list, max_step: float,
                 work: Work, until: float) -> Optional[np.ndarray]:
    """The straight joint-space path (2, n) from ``qs`` to the first of ``goals`` (in the
    order given: within the limits first, then whole turns of the continuous joints) whose
    dense states (:func:`densify`) are all valid, or None.  Tried before any planner: a
    clear straight line is the shortest path, and one batch of checks finds it.  The
    states count as ``work``; a line whose states would take it past ``until`` is not
    tried (a budget is a budget)."""
    seen: list = []
    for g in goals:
        if any(np.array_equal(g, h) for h in seen):
            continue
        seen.append(g)
        line = np.stack([qs, g])
        dense = densify(line, max_step)[1:-1]
        if work.states + len(dense) > until:
            return None
        bad = validator.first_invalid(dense[_bisection_order(len(dense))]) if len(dense) else -1
        work.add(len(dense) if bad < 0 else bad + 1)
        if bad < 0:
            return line
    return None


def _wrapped_goals(qs: np.ndarray, qg: np.ndarray, continuous: np.ndarray, lower: np.ndarray,
                   upper: np.ndarray) -> tuple[np.ndarray, np.ndarray, list]:
    """Bounds and goals: a continuous joint within one turn of the start with goal +- 2 pi,
    every other joint within its limits."""
    lo = np.where(continuous, qs - 2 * np.pi, lower)
    hi = np.where(continuous, qs + 2 * np.pi, upper)
    shifts = [np.array(m) for m in product((-1, 0, 1), repeat=int(continuous.sum()))]
    goals = []
    for m in shifts:
        g = qg.copy()
        g[continuous] += 2 * np.pi * m
        if np.all(g[continuous] >= lo[continuous]) and np.all(g[continuous] <= hi[continuous]):
            goals.append(g)
    return lo, hi, goals


def _check_args(planner: str, limits, continuous):
    """(lower (n,), upper (n,), continuous (n,) bool), or ValueError naming the argument."""
    if planner not in PLANNERS:
        raise ValueError(f"planner must be one of {sorted(PLANNERS)}, got {planner!r}")
    lim = np.asarray(limits, dtype=float)
    if lim.ndim != 2 or lim.shape[1] != 2:
        raise ValueError(f"limits must have shape (n, 2), got {lim.shape}")
    cont = np.zeros(len(lim), bool) if continuous is None else np.asarray(continuous, dtype=bool)
    if cont.shape != (len(lim),):
        raise ValueError(f"continuous must have shape ({len(lim)},), got {cont.shape}")
    return lim[:, 0], lim[:, 1], cont


def plan(validator: StateValidator, q_start: np.ndarray, q_goal: np.ndarray, limits: np.ndarray,
         planner: str = DEFAULT_PLANNER, time_budget_s: float = 5.0,
         max_step: float = MAX_STEP, seed: Optional[int] = None,
         continuous: Optional[np.ndarray] = None) -> PlanResult:
    """Plan a collision-free joint-space path from ``q_start`` to ``q_goal``.

    q_start, q_goal : (n,) [rad].  limits : (n, 2) [rad] joint limits.
    planner : one of :data:`PLANNERS`.  time_budget_s [s] bounds the whole query
    (planning and simplification) by work: ``time_budget_s * STATES_PER_S`` state checks,
    with a wall-clock backstop of ``WALL_SLACK * time_budget_s`` (module doc).  max_step [rad] is the largest
    joint step between checked states.  seed : re-seed OMPL before each attempt (see
    :func:`seed_ompl`); a planner that ends on its first exact solution then repeats its
    path, however long a failed first attempt ran.
    continuous : (n,) bool, joints that may turn past their limits (full turns).  The
    planner first plans within the limits (with :data:`WRAP_FIRST_SHARE` of the budget);
    only if that fails, a second attempt lets those joints move up to one turn either way
    and accepts the goal up to whole turns: the path's angles are then unwrapped
    (``PlanResult.wrapped`` lists the joints whose end value differs from ``q_goal`` by a
    turn).

    Before any planner, the straight line to the goal is tried, then the lines to its
    whole turns, shortest first (:func:`_direct_line`): the first clear one is the path.
    (One planner query to the goal and all its turns at once was tried: with 4 continuous
    joints its 81 goals and the wider space made CoBRA PTP_2 slower, 52 s against 39 s.)
    """
    t0 = time.perf_counter()
    lower, upper, cont = _check_args(planner, limits, continuous)
    qs, qg = (np.asarray(q, dtype=float) for q in (q_start, q_goal))
    checks0 = validator.checks

    def result(ok, reason, path, status, wrapped=()):
        path = np.asarray(path, dtype=float).reshape(-1, len(lower))
        return PlanResult(ok, reason, path, planner, time.perf_counter() - t0, path_length(path),
                          validator.checks - checks0, status, list(wrapped))

    for q, what in ((qs, "start"), (qg, "goal")):
        reason = _check_query(validator, q, lower, upper, what)
        if reason:
            return result(False, reason, [], "INVALID_" + what.upper())
    if np.allclose(qs, qg, rtol=0.0, atol=1e-12):
        return result(True, None, qs[None], "EXACT_SOLUTION")
    work = Work(t0 + WALL_SLACK * time_budget_s)
    states = time_budget_s * STATES_PER_S
    attempts = [(lower, upper, [qg], states)]
    if cont.any():  # within the limits first, with part of the budget
        attempts = [(lower, upper, [qg], WRAP_FIRST_SHARE * states),
                    (*_wrapped_goals(qs, qg, cont, lower, upper), states)]

    def turned(end: np.ndarray) -> list[int]:
        return [int(j) for j in np.flatnonzero(np.abs(end - qg) > 1e-9)]

    goals = attempts[-1][2]
    direct = _direct_line(validator, qs, [qg, *sorted(goals, key=lambda g: float(np.abs(g - qs).max()))],
                          max_step, work, states)
    if direct is not None:
        return result(True, None, direct, "EXACT_SOLUTION", turned(direct[-1]))
    name = ""
    for k, (lo, hi, goals, until) in enumerate(attempts):
        if seed is not None:  # each attempt from its own seed: a time-limited attempt that fails
            seed_ompl(seed + 7919 * k)  # must not leave the next one a load-dependent RNG state
        path, name = _solve(validator, qs, goals, lo, hi, planner, work, until, max_step)
        if path is None:
            continue
        if any_invalid(validator, densify(path, max_step)):
            return result(False, f"dense re-check (joint step <= {math.degrees(max_step):.2g} deg) found a "
                          f"colliding state on the {planner} path", [], "DENSE_CHECK_FAILED")
        return result(True, None, path, name, turned(path[-1]))
    turns = " (also with full turns of the continuous joints)" if cont.any() else ""
    return result(False, f"{planner} found no path within the {time_budget_s:g} s budget "
                  f"({states:.0f} state checks){turns} ({name})", [], name)
