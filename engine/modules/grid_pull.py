"""Pull a continuous design onto the catalog grid along the set of designs that meet the task.

A continuous design of an n-joint arm for N TSLs lies on a set of designs that meet the
task with (3 + N) n - 6 N free dimensions (4 for a 4-DoF arm and 4 full poses), or among
finitely many when that count is <= 0.  A random point of that set is rarely near a
buildable one, and rounding it entry by entry (:func:`engine.modules.as_built._round_all`) only
works when the first roundings' slack absorbs the rest.  Here the whole design moves at
once, by Gauss-Newton on the pose residuals plus penalty residuals whose weight grows
(a continuation):

  1. sparsity: ``w sqrt(|length| + eps)`` per a and d, so lengths that the task does not
     need go to 0 (no link module; intersecting axes take the finer slot grid).  Arms
     with fewer link modules are also the cheaper ones;
  2. grid: ``w (v - g(v)) / unit`` per DH entry, g the nearest catalog value
     (:func:`engine.modules.mapping.map_dh`: offered lengths or 0; twists on the port grid
     where a != 0, else on the slot grid) and unit its grid step.

The result is snapped by the caller (as-built step "pulled to the grid") and its joint
values re-solved; nothing here decides feasibility.
"""
from __future__ import annotations

import time

import numpy as np
from scipy.optimize import least_squares

from modsynth.engine import parallel
from modsynth.engine.modules.catalog import Catalog
from modsynth.engine.modules.mapping import map_dh
from modsynth.engine.synthesis.objective import make_problem, pack, unpack
from modsynth.engine.synthesis.search import refine_design
from modsynth.engine.synthesis.solver import Solver
from modsynth.engine.task import Task

SPARSITY_WEIGHTS = (0.3, 1.0, 3.0, 0.0)  # the last stage (0) polishes the pose alone
GRID_WEIGHTS = (0.3, 1.0, 3.0, 10.0, 30.0)
EPS = 1e-4  # [m] smooths sqrt at a zero length
NFEV = 40  # Gauss-Newton evaluations per continuation stage


def _units(snapped: np.ndarray, cat: Catalog) -> np.ndarray:
    """(n, 3) grid step of every DH entry of a snapped table: the smallest step of the
    offered lengths (a, d), the port or slot step of the twists (by a != 0)."""
    tu = cat.twist_unit
    units = np.empty(snapped.shape)
    units[:, 0], units[:, 2] = cat.links.step("perpendicular"), cat.links.step("parallel")
    units[:, 1] = np.radians(np.where(snapped[:, 0] != 0.0, tu.port_step_deg, tu.slot_step_deg))
    return units


def pull_to_grid(task: Task, dh: np.ndarray, theta: np.ndarray,
                 sparse_first: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Move the design (dh (n, 3) [m, rad, m], theta (N, n) [rad]) toward the catalog
    grid (after a sparsity stage when ``sparse_first``) while keeping its pose residuals
    small (module doc).  The sparsity stage finds arms with zero lengths that the design
    is far from; it loses designs already near the grid with few zero lengths, so
    callers try both.

    Returns (dh (n, 3), theta (N, n)), continuous, near the grid; the caller snaps them.
    """
    spec, cat = task.spec, task.catalog
    n = dh.shape[0]
    prob = make_problem(task, n)
    N = prob.N
    x0 = pack(dh, theta)
    free = prob.lo < prob.hi
    solver = Solver(prob, free, x0)
    lengths = np.r_[0:n, 2 * n:3 * n]  # a then d entries of the full vector
    rows = np.arange(3 * n)

    def sparse(x: np.ndarray, w: float) -> tuple[np.ndarray, np.ndarray]:
        v = np.abs(x[lengths]) + EPS
        G = np.zeros((len(lengths), len(x)))
        G[np.arange(len(lengths)), lengths] = w * 0.5 / np.sqrt(v) * np.where(x[lengths] < 0, -1.0, 1.0)
        return w * np.sqrt(v), G

    def grid(x: np.ndarray, w: float) -> tuple[np.ndarray, np.ndarray]:
        table, _ = unpack(x, n, N)
        snapped = map_dh(table, cat, spec.bounds).dh
        unit = _units(snapped, cat).T.ravel()  # full-vector order: a..., alpha..., d...
        G = np.zeros((3 * n, len(x)))
        G[rows, rows] = w / unit
        return w * (x[:3 * n] - snapped.T.ravel()) / unit, G

    z = x0[free]
    stages = ((sparse, SPARSITY_WEIGHTS),) if sparse_first else ()
    for penalty, weights in stages + ((grid, GRID_WEIGHTS),):
        for w in weights:
            def fun(zz: np.ndarray, w: float = w, penalty=penalty) -> tuple[np.ndarray, np.ndarray]:
                x = solver.full(zz)
                r, J = solver.ev.pose(x)
                g, G = penalty(x, w)
                return np.concatenate([r, g]), np.concatenate([J, G])[:, free]

            sol = least_squares(lambda zz: fun(zz)[0], np.clip(z, solver.lo, solver.hi),
                                jac=lambda zz: fun(zz)[1], bounds=(solver.lo, solver.hi), method="trf",
                                max_nfev=NFEV, xtol=1e-10, ftol=1e-10)
            z = solver.wrap(sol.x)
    return unpack(solver.full(z), n, N)


def grid_starts(task: Task, n: int, deadline: float, starts: int, executor=None, first: int = 0,
                progress=None):
    """Buildable designs found cheaply: from each of ``starts`` seeded random starts, one
    Gauss-Newton solve of the pose (no clearance phases), then, where the pose is within
    tolerance, both pulls to the grid, each snapped to the catalog and its joint values
    re-solved (with the clearance phases) and checked exactly.

    Yields ``(dh (n, 3), theta (N, n), evaluation)`` of every snapped design that meets
    the task with its link boxes (:func:`engine.synthesis.search.evaluate_design` feasible),
    until ``deadline`` (time.monotonic()) or the starts run out; ``first`` skips the
    first starts (the same random starts are drawn, so starts 0..7 and then 8..31 are
    starts 0..31 in two parts).  A continuous design
    costs the multi-start its clearance phases (SLSQP) before it can be pulled; here a
    pose-only solve is enough to start from, so many more designs are pulled per second.
    The starts run on ``executor`` (:func:`engine.parallel.ordered_map`; None: inline), each
    a work item on the inherited task, yielded in start order; ``progress`` (a callable
    of the fraction done) after each start.
    """
    prob = make_problem(task, n)
    free = prob.lo < prob.hi
    rng = np.random.default_rng([task.spec.seed, n, 1])
    drawn = [rng.uniform(prob.lo[free], prob.hi[free]) for _ in range(starts)]
    z0s = ((n, z0, deadline) for z0 in drawn[first:])
    count = max(starts - first, 1)
    if executor is None:
        with parallel.executor_for({"task": task}, 1) as inline:
            yield from _found(parallel.ordered_map(inline, _grid_start, z0s), count, progress)
    else:
        yield from _found(parallel.ordered_map(executor, _grid_start, z0s), count, progress)


def _found(results, count: int, progress=None):
    """The designs among ``results``; ``progress(fraction of the count done)`` after each."""
    for k, r in enumerate(results):
        if progress is not None:
            progress((k + 1) / count)
        if r is not None:
            yield r


def _grid_start(n: int, z0: np.ndarray, deadline: float):
    """One start of :func:`grid_starts` (a work item on the inherited task): the design
    it yields, or None."""
    task = parallel.inherited("task")
    if time.monotonic() > deadline:
        return None
    spec, cat = task.spec, task.catalog
    prob = make_problem(task, n)
    free = prob.lo < prob.hi
    solver = Solver(prob, free, np.where(free, 0.0, prob.lo))
    z = solver.phase_a(z0, hinge=False)
    if not solver.pose_ok(z):
        return None
    dh, theta = unpack(solver.full(z), n, prob.N)
    one = task.with_starts(1)
    for sparse_first in (False, True):
        table, th = pull_to_grid(task, dh, theta, sparse_first)
        m = map_dh(table, cat, spec.bounds)
        ev = refine_design(one, m.dh, th, np.ones(m.dh.shape, bool))  # joint values only
        if ev["feasible"]:
            return m.dh, np.asarray(ev["joint_values"], dtype=float), ev
    return None
