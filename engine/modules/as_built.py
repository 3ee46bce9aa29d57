"""The as-built arm: snap the DH table to the hardware, re-solve, re-check.

Steps (each is recorded in ``attempts``):
  1. ``snapped``: snap every length to the catalog offering and every twist to the
     slot (10 deg) or port (30 deg) grid (:func:`engine.modules.mapping.map_dh`), then
     re-solve only the joint values with every DH entry held
     (:func:`engine.synthesis.search.refine_design`) and re-check tolerances and exact
     clearances (:func:`engine.synthesis.search.evaluate_design`).
  2. ``pulled to the grid``, then ``pulled to the grid (sparse first)``, only when step 1
     is infeasible and ``pull`` is set: the continuous design moved toward the grid (toward
     zero lengths first) by a penalty continuation (:func:`engine.modules.grid_pull.pull_to_grid`),
     snapped, its joint values re-solved.  The whole-job search leaves it out: on the
     bench's tasks (the paper case, CoBRA PTP_2/PTP_3, a seed of every witness family)
     it made none of 27 multi-start designs buildable and cost a quarter of their
     as-built time; the two rounding steps made the three that were.
  3. ``lengths re-optimized``, only when step 2 is infeasible: hold the twists at their
     realizable values and the zero lengths at zero, re-optimize the non-zero lengths
     and the joint values (continuous), then try the offered lengths around that
     optimum: each non-zero length rounded down or up to the catalog grid, ranked by the
     first-order prediction of the re-solve's worst TSL error
     (:func:`engine.modules.linear_rounding.linear_candidates`; at most ``grid_trials``,
     and after the first only those predicted within ``LINEAR_GATE`` of the tolerance),
     each re-solved from its predicted joint values, stopping at the first feasible one.
     On the 8 multi-start designs of a 5-joint witness task (5dof_6poses, seed 2) at
     dof 5 the ranking made 5 buildable in 16 trials (3 at the first), the nearest-lengths-
     first order of before 3 (none in its first 4, the search's budget).
  4. ``twists and lengths rounded one at a time``, only when step 3 found nothing: from
     the continuous design, snap the entry nearest its grid and re-optimize every free
     entry and the joint values, until all are on the grid (:func:`_round_all`).
  5. ``lengths rounded one at a time``, only when step 4 found nothing: from the step-3
     optimum, snap the free length nearest its grid, re-optimize the remaining free
     lengths and the joint values, and repeat until every length is on the grid.
The first feasible attempt is the as-built design; when none is, the best of them is
reported with ``feasible: false`` and the violations.  Re-solves use at most
``AS_BUILT_STARTS`` multi-starts (the first start is always the given design).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from modsynth.engine.spec import TaskSpec
from modsynth.engine.modules.catalog import Catalog
from modsynth.engine.modules.grid_pull import pull_to_grid
from modsynth.engine.modules.linear_rounding import length_grid, linear_candidates, twist_grid
from modsynth.engine.synthesis.kinematics import dh_to_rows
from modsynth.engine.modules.mapping import Mapping, map_dh, snap_length
from modsynth.engine.synthesis.search import refine_design
from modsynth.engine.task import Task

MAX_GRID_TRIALS = 16
AS_BUILT_STARTS = 4  # multi-starts of each re-solve (the first start is the given design)
LINEAR_GATE = 2.0  # predicted worst normalized TSL error past which no further grid table is tried
_KEYS = ("objective", "tsl_errors", "min_obstacle_clearance", "min_self_clearance", "feasible", "violations")


@dataclass
class AsBuilt:
    """The as-built design: its mapping, joint values (N, n) [rad] and check."""

    mapping: Mapping
    theta: np.ndarray
    evaluation: dict
    attempts: list[dict]

    @property
    def feasible(self) -> bool:
        return bool(self.evaluation["feasible"])

    def to_dict(self) -> dict:
        d = {"dh": dh_to_rows(self.mapping.dh),
             "joint_values": self.theta.tolist()}
        d.update({k: self.evaluation[k] for k in _KEYS})
        d["twists"] = [t.to_dict() for t in self.mapping.twists]
        d["attempts"] = self.attempts
        return d


def _solve_theta(task: Task, mapping: Mapping, theta: np.ndarray) -> tuple[np.ndarray, dict]:
    """Re-solve only the joint values of the as-built arm (every DH entry held)."""
    ev = refine_design(task, mapping.dh, theta, np.ones(mapping.dh.shape, bool))
    return np.asarray(ev["joint_values"], dtype=float), ev


def _merit(ev: dict) -> tuple:
    return (not ev["feasible"], len(ev["violations"]), ev["objective"])


def build_as_built(task: Task, dh: np.ndarray, theta: np.ndarray, progress=None, starts: int = AS_BUILT_STARTS,
                   grid_trials: int = MAX_GRID_TRIALS, last_resort: bool = True, pull: bool = True) -> AsBuilt:
    """Snap ``dh`` (n, 3) to the task's catalog, re-solve from ``theta`` (N, n) [rad] and re-check.

    progress : optional ``f(fraction, message)``, called after every attempt.
    starts : multi-starts of the step-1 and step-3 re-solves; grid_trials : at most this
    many step-4 grid tables; last_resort : run step 5; pull : run step 2 (the whole-job
    search, which checks several continuous designs per DoF, spends less on each).
    """
    def report(attempts: list[dict]) -> None:
        if progress is not None:
            a = attempts[-1]
            progress(min(1.0, len(attempts) / (grid_trials + 2)),
                     f"as-built attempt {len(attempts)} ({a['step']}): {'feasible' if a['feasible'] else 'not feasible'}")

    cat = task.catalog
    task = task.with_starts(min(task.spec.max_starts, starts))
    spec = task.spec
    dh = np.asarray(dh, dtype=float)
    theta = np.atleast_2d(np.asarray(theta, dtype=float))
    attempts: list[dict] = []
    best: list[AsBuilt] = []
    solved: list[np.ndarray] = []  # the re-solved joint values of every attempt

    def attempt(step: str, table: np.ndarray, th: np.ndarray, solve_task: Task) -> bool:
        """Map ``table`` to the catalog, re-solve its joint values from ``th``, record it."""
        m = map_dh(table, cat, spec.bounds)
        th, ev = _solve_theta(solve_task, m, th)
        attempts.append(_record(step, m, ev))
        solved.append(th)
        report(attempts)
        if not best or _merit(ev) < _merit(best[0].evaluation):
            best[:] = [AsBuilt(m, th, ev, attempts)]
        return bool(ev["feasible"])

    if attempt("snapped", dh, theta, task):
        return best[0]
    one_start = task.with_starts(1)
    for sparse_first in ((False, True) if pull else ()):
        if attempt("pulled to the grid" + (" (sparse first)" if sparse_first else ""),
                   *pull_to_grid(task, dh, theta, sparse_first), one_start):
            return best[0]
    snapped = map_dh(dh, cat, spec.bounds).dh
    fixed = np.zeros(dh.shape, bool)
    fixed[:, 1] = True
    fixed[:, [0, 2]] = snapped[:, [0, 2]] == 0.0
    ref = refine_design(task, snapped, solved[0], fixed)
    ref_dh, ref_theta = np.asarray(ref["dh"]), np.asarray(ref["joint_values"])
    for k, (cand, th, predicted) in enumerate(linear_candidates(task, ref_dh, ref_theta, grid_trials, fixed)):
        if k and predicted > LINEAR_GATE:
            break
        if attempt("lengths re-optimized", cand, th, one_start):
            return best[0]
    dh0, th0 = _round_all(one_start, dh, theta,
                          tick=lambda k, m: progress and progress(len(attempts) / (grid_trials + 2),
                                                                  f"as-built rounding {k}/{m}"))
    if dh0 is not None and attempt("twists and lengths rounded one at a time", dh0, th0, one_start):
        return best[0]
    if last_resort:
        dh3, th3 = _sequential_rounding(one_start, ref_dh, ref_theta, fixed)
        attempt("lengths rounded one at a time", dh3, th3, task)
    return best[0]


def _length_cells(free: np.ndarray) -> list[tuple[int, int]]:
    """(row, column) of the free lengths (a: column 0, d: column 2) of a (n, 3) mask."""
    return [(int(i), int(c)) for i, c in zip(*np.nonzero(free)) if c != 1]


def _nearest_lengths(value: float, col: int, cat: Catalog, spec: TaskSpec) -> np.ndarray:
    """Realizable lengths (within the bounds when any is) for DH column ``col``, nearest first."""
    lo, hi = spec.bounds.a if col == 0 else spec.bounds.d
    grid = cat.links.realizable("perpendicular" if col == 0 else "parallel") * np.sign(value or 1.0)
    inside = (grid >= lo - 1e-12) & (grid <= hi + 1e-12)
    grid = grid[inside] if inside.any() else grid
    return grid[np.argsort(np.abs(grid - value))]


def _sequential_rounding(task: Task, dh: np.ndarray, theta: np.ndarray,
                         fixed: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Snap the free lengths one at a time, re-optimizing the others and the joint values
    after each: the length nearest its grid first, so the continuous rest absorbs each
    rounding.  Returns (dh (n, 3) on the grid, theta (N, n))."""
    spec, cat = task.spec, task.catalog
    dh, theta, fixed = np.array(dh, dtype=float), np.asarray(theta, dtype=float), fixed.copy()
    while cells := _length_cells(~fixed):
        snaps = [(abs(g - dh[i, c]), i, c, g) for i, c in cells
                 for g in _nearest_lengths(dh[i, c], c, cat, spec)[:1]]
        _, i, c, g = min(snaps)
        dh[i, c], fixed[i, c] = g, True
        ev = refine_design(task, dh, theta, fixed)
        dh, theta = np.asarray(ev["dh"], dtype=float), np.asarray(ev["joint_values"], dtype=float)
    return dh, theta


def _round_all(task: Task, dh: np.ndarray, theta: np.ndarray, tick=lambda k, m: None) -> tuple[np.ndarray | None, np.ndarray]:
    """Snap the DH entries to the catalog one at a time, re-optimizing the free rest.

    The entry nearest its grid (in grid steps) first: a twist to the port grid where its
    row's length a snaps to a non-zero value, else to the slot grid; a length to the
    offered lengths or 0.  A continuous design lies on a manifold of designs that meet
    the task (as many dimensions as the task leaves free); each snap moves along it, so a
    buildable design near it is reached where the first snaps' slack absorbs the rest.
    When the re-solve after a snap misses the task, the entry's other neighbouring grid
    value is tried; when that misses too, the rounding stops (returns (None, theta)).
    Returns (dh (n, 3) on the grid, theta (N, n)) of a design that meets the task.
    ``tick(k, total)`` is called before each re-solve (progress, and so cancellation).
    """
    spec, cat = task.spec, task.catalog
    dh, theta = np.array(dh, dtype=float), np.asarray(theta, dtype=float)
    fixed = np.zeros(dh.shape, bool)
    while not fixed.all():
        tick(int(fixed.sum()) + 1, fixed.size)
        options = [(_grid_neighbours(dh, int(i), int(c), cat, spec), int(i), int(c))
                   for i, c in zip(*np.nonzero(~fixed))]
        (near, far), i, c = min(options, key=lambda o: o[0][0][0])
        fixed[i, c] = True
        for _, g in (near, far):
            trial = dh.copy()
            trial[i, c] = g
            ev = refine_design(task, trial, theta, fixed)
            if ev["feasible"]:
                break
        else:
            return None, theta
        dh, theta = np.asarray(ev["dh"], dtype=float), np.asarray(ev["joint_values"], dtype=float)
    return dh, theta


def _grid_neighbours(dh: np.ndarray, i: int, c: int, cat: Catalog, spec: TaskSpec) -> list[tuple[float, float]]:
    """The two grid values nearest DH entry (i, c), nearest first, as (distance in grid
    steps, value): twists on the port grid where a_i snaps to a non-zero length, else on
    the slot grid (within ``bounds.alpha``); lengths from the offered ones or 0."""
    b = spec.bounds
    if c == 1:
        port = snap_length(dh[i, 0], cat.links.realizable("perpendicular"), tuple(b.a)) != 0.0
        grid = twist_grid(cat, b.alpha, port)
        unit = np.radians(cat.twist_unit.port_step_deg if port else cat.twist_unit.slot_step_deg)
    else:
        grid = length_grid(cat, b.a if c == 0 else b.d, c)
        unit = cat.links.step("perpendicular" if c == 0 else "parallel")
    order = np.argsort(np.abs(grid - dh[i, c]))[:2]
    out = [(float(abs(grid[k] - dh[i, c]) / unit), float(grid[k])) for k in order]
    return out if len(out) == 2 else out * 2


def _record(step: str, mapping: Mapping, ev: dict) -> dict:
    return {"step": step, "dh": mapping.dh.tolist(), "feasible": bool(ev["feasible"]),
            "objective": ev["objective"], "violations": ev["violations"]}
