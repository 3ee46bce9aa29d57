"""Minimal-DoF synthesis: the paper's bi-level search (its section 2), made exact.

Outer level: binary search over the sorted ``dof_candidates`` (the paper's
Algorithm 1), corrected to return the *smallest candidate found feasible* rather than
the last one tried.  For [2..8] the first DoF tried is 5.

Inner level, for one DoF n, a seeded multi-start over the (3 + N) n variables:
  1. phase A: bounded Gauss-Newton (scipy ``least_squares``, trf) on the normalized
     pose residuals, with analytic Jacobians (see :mod:`engine.synthesis.objective`);
  2. when the pose is within tolerance but a clearance is short: phase A again with
     hinge residuals on the clearances, then, if still not feasible, phase B: SLSQP
     minimizing the pose error with clearance >= delta constraints and the bounds,
     analytic gradients;
  3. the exact check (:func:`evaluate_design`): every TSL within its tolerances and
     every exact box clearance (python-fcl) >= delta.
The multi-start stops at the first feasible design.  Starts use
``np.random.default_rng([seed, n])``, so a spec and seed give the same result.

Orientation error is the rotation geodesic.  The paper's f = sqrt(P_err) + sqrt(O_err)
is reported as ``objective`` with O_err the sum of squared geodesics.
"""
from __future__ import annotations

import copy
import itertools
import time
from dataclasses import dataclass, field
from typing import Callable, Iterator, Optional

import numpy as np
from threadpoolctl import threadpool_limits

from modsynth.engine import parallel
from modsynth.engine.precheck import reach_refusal
from modsynth.engine.synthesis.collision import exact_clearances
from modsynth.engine.synthesis.kinematics import dh_to_rows, forward_kinematics
from modsynth.engine.synthesis.link_model import segments
from modsynth.engine.synthesis.objective import Evaluator, Problem, make_problem, pack, unpack
from modsynth.engine.synthesis.solver import Solver
from modsynth.engine.task import Task, base_pose_at, placed

Progress = Callable[[float, str], None]


@dataclass
class Attempt:
    """The best design of one inner solve."""

    dof: int
    feasible: bool
    x: Optional[np.ndarray]
    evaluation: Optional[dict]
    reason: str
    seconds: float
    starts: int = 0
    cut: bool = False  # the time limit stopped the starts of an infeasible attempt

    @property
    def decided(self) -> bool:
        """Whether this DoF was shown feasible, or infeasible by all its starts or by the
        reach bound (not cut by the time limit)."""
        return self.feasible or not self.cut and (self.starts > 0 or self.x is None)


def evaluate_design(task: Task, dh: np.ndarray, theta: np.ndarray, base: Optional[np.ndarray] = None) -> dict:
    """Exact check of a design: tolerances and box clearances (python-fcl).

    dh : (n, 3) columns a [m], alpha [rad], d [m]; theta : (N, n) [rad].
    Returns a dict with ``tsl_errors`` [{position [m] (distance), orientation [rad] (the
    geodesic, or the tool axis tilt for a free roll) or None}],
    ``objective`` (the paper's f), ``min_obstacle_clearance``, ``min_self_clearance``
    (m, None when nothing is checked), ``feasible`` and ``violations`` (text): the
    ``reach_violations`` (tolerances), then the ``clearance_violations`` (link boxes).
    base : the base's [x, y, z, yaw] (4,) in the base region (default: the task's base).
    """
    spec, scene = task.spec, task.scene
    dh = np.asarray(dh, dtype=float)
    theta = np.atleast_2d(np.asarray(theta, dtype=float))
    if base is not None:
        task = placed(task, base_pose_at(task.spec.base_pose.rpy[:2], base))
    prob = make_problem(task, dh.shape[0])
    ep, eo = Evaluator(prob).tsl_errors(pack(dh, theta))
    frames = forward_kinematics(dh, theta, prob.base)
    obst, selfc = exact_clearances(segments(dh, frames), spec.link_width, scene)
    min_o = float(obst.min()) if np.isfinite(obst).any() else None
    min_s = float(selfc.min()) if selfc.size else None
    clear: list[str] = []
    reach = [f"{task.row_name(j)}: {why}" for j, why in enumerate(prob.tol.misses(frames[:, -1])) if why]
    if min_o is not None and min_o < prob.delta:
        j, s, o = np.unravel_index(np.argmin(obst), obst.shape)
        clear.append(f"{task.row_name(int(j))}: link segment {s} is {min_o:.4f} m from {scene.names[o]} (< delta {prob.delta} m)")
    if min_s is not None and min_s < prob.delta:
        clear.append(f"self clearance {min_s:.4f} m < delta {prob.delta} m")
    viol = reach + clear
    return {
        "reach_violations": reach,
        "clearance_violations": clear,
        "tsl_errors": [{"position": float(ep[j]), "orientation": float(eo[j]) if prob.has_ori[j] else None}
                       for j in range(prob.N)],
        "objective": float(np.sqrt(np.sum(ep**2)) + np.sqrt(np.sum(eo**2))),
        "min_obstacle_clearance": min_o,
        "min_self_clearance": min_s,
        "feasible": not viol,
        "violations": viol,
    }


def solve_inner(task: Task, n: int, deadline: float,
                progress: Optional[Progress] = None, x_start: Optional[np.ndarray] = None,
                free: Optional[np.ndarray] = None,
                on_feasible: Optional[Callable[[np.ndarray, dict, int], Optional[bool]]] = None,
                executor=None, with_base: bool = False, runs: Optional[list] = None,
                max_starts: Optional[int] = None) -> Attempt:
    """Multi-start solve for an n-joint arm; stops at the first accepted feasible design.

    x_start : optional full design vector (3n + nN,) used as the first start; it also
    provides the values of entries that ``free`` (bool, same shape) holds fixed.
    on_feasible : called with (x, evaluation, start index) of every continuous-feasible start; True
    accepts it (the search stops), False rejects it and the starts go on, None rejects
    it and stops.  Without it the first feasible design is accepted.  ``Attempt.starts``
    counts the starts run.  executor : the starts run as work items there, ahead of the
    caller (:func:`engine.parallel.ordered_map`, on the inherited task), and are taken in
    start order, so the result does not depend on it; None runs them here, one by one.
    with_base : the base pose is a variable in the task's base region (x then ends with
    the base's [x, y, z, yaw]; :func:`engine.synthesis.objective.make_problem`).
    runs : the results of this multi-start's starts, in start order, from an earlier solve of
    the same problem (this ``task``, ``with_base``, no ``x_start`` or ``free``): they are taken
    instead of run again, and each start run here (not cut by the deadline) is appended.  The
    binary search's probe and the whole-job search's multi-start at a DoF draw the same starts
    (the same seed), so the second one re-ran the first one's starts (PTP_2: 6 starts, 2.9 s).
    max_starts : the starts (default and at most ``spec.max_starts``; :func:`probe_starts`).
    """
    t0 = time.monotonic()
    spec = task.spec
    prob = make_problem(task, n, with_base)
    reach = reach_refusal(task, n)
    if reach:
        return Attempt(n, False, None, None, reach, time.monotonic() - t0)
    free = np.asarray(prob.lo < prob.hi) if free is None else (free & (prob.lo < prob.hi))
    rng = np.random.default_rng([spec.seed, n])
    x_fixed = np.where(prob.lo < prob.hi, 0.0, prob.lo) if x_start is None else np.asarray(x_start, float)
    solver = Solver(prob, free, x_fixed, deadline)
    count = spec.max_starts if max_starts is None else max(1, min(spec.max_starts, max_starts))
    solver.tick = _throttled(progress, n, count)
    if x_start is not None or runs is None:
        runs = []  # nothing to reuse, and nobody reads what is recorded
    known = [_copied(r) for r in runs[:count]]

    def starts():
        for k in range(count):
            if time.monotonic() > deadline and k >= len(known):
                return
            z0 = np.asarray(x_start, float)[free] if k == 0 and x_start is not None else \
                rng.uniform(prob.lo[free], prob.hi[free])
            if k < len(known):  # its result is known: the draw only keeps the sequence
                continue
            # inline: this solver (its tick reports progress); a worker builds its own
            yield (solver, k, z0, task) if executor is None else ((n, free, x_fixed, deadline, with_base), k, z0, None)

    ran_here = map(lambda item: _run_start(*item), starts()) if executor is None else \
        parallel.ordered_map(executor, _run_start, starts())
    best_z, best_merit, feasible_ev, ran = None, np.inf, None, 0
    for k, (z, m, ev) in enumerate(itertools.chain(known, ran_here)):
        ran = k + 1
        if k >= len(runs) and time.monotonic() <= deadline:
            runs.append(_copied((z, m, ev)))
        if m < best_merit:
            best_z, best_merit = z, m
        if ev is not None:  # the pose within tolerance: the exact check was made
            verdict = True if not ev["feasible"] or on_feasible is None else on_feasible(solver.full(z), ev, k)
            if ev["feasible"] and verdict:
                best_z, feasible_ev = z, ev
            elif ev["feasible"] and verdict is None:
                break
        if progress is not None:
            progress((k + 1) / count, f"dof {n}: start {k + 1}/{count}"
                     + (" feasible" if feasible_ev else ""))
        if feasible_ev:
            break
    if isinstance(ran_here, Iterator) and hasattr(ran_here, "close"):
        ran_here.close()  # cancel the starts run ahead
    if best_z is None:
        return Attempt(n, False, None, None, "time limit reached before the first start",
                       time.monotonic() - t0, cut=True)
    x = solver.full(best_z)
    ev = feasible_ev or evaluate_design(task, *unpack(x, n, prob.N), base_vars(prob, x))
    best = Attempt(n, ev["feasible"] and (feasible_ev is not None or on_feasible is None), x, ev,
                   "; ".join(ev["violations"]) or "no feasible design was accepted", 0.0, ran)
    best.seconds = time.monotonic() - t0
    if not best.feasible:
        best.cut = time.monotonic() > deadline
        best.reason = (f"no feasible design in {best.starts} starts"
                       + (" (cut by the time limit)" if best.cut else "") + f"; best: {best.reason}")
    return best


def _copied(run: tuple) -> tuple:
    """A start's (z, merit, evaluation) that its reader may change freely."""
    z, m, ev = run
    return np.array(z), m, copy.deepcopy(ev)


def _run_start(solver, k: int, z0: np.ndarray, task: Optional[Task]) -> tuple[np.ndarray, float, Optional[dict]]:
    """One start of :func:`solve_inner` from z0 (the free entries): (z, merit, the exact
    evaluation where the pose is within tolerance, else None).  ``solver`` is the caller's
    :class:`Solver`, or (n, free, x_fixed, deadline) to build one on the inherited task
    (a work item in a worker process; ``task`` None)."""
    if isinstance(solver, tuple):
        n, free, x_fixed, deadline, with_base = solver
        task = parallel.inherited("task")
        solver = Solver(make_problem(task, n, with_base), free, x_fixed, deadline)
    solver.tick.start = k  # type: ignore[attr-defined]
    z = solver.phase_a(z0, hinge=False)
    # the constrained phases only pay off where the pose itself is reachable: from a
    # pose-only local minimum above tolerance they cannot do better; and SLSQP only where
    # the short clearances can move (Solver.fixable); the exact check then decides
    if solver.pose_ok(z) and not solver.clear(z):
        z = solver.phase_a(z, hinge=True)
        if not (solver.pose_ok(z) and solver.clear(z)) and solver.fixable(z):
            z = solver.phase_b(z)
    m = solver.merit(z)
    x = solver.full(z)
    ev = evaluate_design(task, *unpack(x, solver.prob.n, solver.prob.N), base_vars(solver.prob, x)) \
        if solver.pose_ok(z) else None
    return z, m, ev


def base_vars(prob, x: np.ndarray) -> Optional[np.ndarray]:
    """The base's [x, y, z, yaw] (4,) of design vector x, or None when the base is fixed."""
    return np.asarray(x[-prob.nb:], dtype=float) if prob.nb else None


def _throttled(progress: Optional[Progress], n: int, starts: int, every_s: float = 1.0):
    """A per-iteration tick that reports progress (and so checks cancellation) at most
    every ``every_s`` seconds while one start runs; its ``start`` attribute is the index."""
    last = [time.monotonic()]

    def tick() -> None:
        now = time.monotonic()
        if progress is not None and now - last[0] >= every_s:
            last[0] = now
            progress(tick.start / starts, f"dof {n}: start {tick.start + 1}/{starts} running")  # type: ignore[attr-defined]

    tick.start = 0  # type: ignore[attr-defined]
    return tick


@dataclass
class SynthesisResult:
    """Outcome of :func:`synthesize`; :meth:`to_dict` is the ``result.json`` document."""

    status: str  # "succeeded" | "infeasible"
    reason: str
    dof: Optional[int]
    x: Optional[np.ndarray]
    evaluation: Optional[dict]
    search: list[dict] = field(default_factory=list)
    seconds: float = 0.0
    untried: list[int] = field(default_factory=list)  # not decided: the time limit came first
    base_pose: Optional[dict] = None  # the base chosen in the base region ({position, rpy})

    def to_dict(self) -> dict:
        d: dict = {"status": self.status, "reason": self.reason, "dof": self.dof,
                   "dh": None, "joint_values": None, "objective": None, "tsl_errors": None,
                   "min_obstacle_clearance": None, "min_self_clearance": None}
        if self.x is not None and self.dof is not None:
            n = self.dof
            N = (len(self.x) - 3 * n - (4 if self.base_pose else 0)) // n
            dh, theta = unpack(self.x, n, N)
            d["dh"] = dh_to_rows(dh)
            d["joint_values"] = theta.tolist()
            for k in ("objective", "tsl_errors", "min_obstacle_clearance", "min_self_clearance"):
                d[k] = self.evaluation[k]
        if self.base_pose is not None:
            d["base_pose"] = self.base_pose
        d["search"] = self.search
        d["seconds"] = self.seconds
        d["untried_dof"] = self.untried
        return d


def binary_search_order(candidates: list[int], feasible: Callable[[int], bool]) -> Optional[int]:
    """The paper's Algorithm 1, corrected: the smallest candidate found feasible.

    Assumes feasibility is monotone in the DoF; ``feasible`` is called on the
    candidates the search visits (A[floor((lo + hi) / 2)] first).
    """
    lo, hi, best = 0, len(candidates) - 1, None
    while lo <= hi:
        m = (lo + hi) // 2
        if feasible(candidates[m]):
            best, hi = candidates[m], m - 1
        else:
            lo = m + 1
    return best


#: a binary-search probe where the TSLs fix this many pose components more than an n-joint arm
#: has unknowns (a whole pose's worth: Task.spare_unknowns <= -6) runs at most PROBE_OVERDETERMINED_STARTS
#: starts.  On the bench's 103 witness tasks of seeds 0-9, 2 of 68 such probes found a feasible design
#: in 64 starts (at starts 1 and 25; the one at 25 had no buildable design at that DoF, so its job
#: ends at the same DoF, 2.2 s sooner); the others each spent 0.5-2 s of one core (issue 21).
PROBE_OVERDETERMINED, PROBE_OVERDETERMINED_STARTS = 6, 16


def probe_starts(task: Task, n: int) -> int:
    """The starts of the binary search's probe at DoF n: ``spec.max_starts``, or at most
    ``PROBE_OVERDETERMINED_STARTS`` where :meth:`Task.spare_unknowns` <= -``PROBE_OVERDETERMINED``
    (a count, so the same spec and seed give the same search anywhere)."""
    spare = task.spare_unknowns(n)
    if spare is not None and spare <= -PROBE_OVERDETERMINED:
        return min(task.spec.max_starts, PROBE_OVERDETERMINED_STARTS)
    return task.spec.max_starts


def synthesize(task: Task, progress: Optional[Progress] = None,
               deadline: Optional[float] = None, executor=None,
               runs: Optional[dict[int, list]] = None) -> SynthesisResult:
    """Find the arm with the fewest joints among ``task.spec.dof_candidates`` that does the task.

    BLAS runs single-threaded here: the matrices are small (tens of columns) and with
    several worker processes on few cores, threaded OpenBLAS spins and makes one SVD
    ~100x slower.  executor : where each probe's starts run (:func:`solve_inner`; the
    result does not depend on it).  runs : filled with each probe's start results, by DoF
    (:func:`solve_inner`'s ``runs``), for a later multi-start of the same task to reuse.
    """
    with threadpool_limits(limits=1):
        return _synthesize(task, progress, deadline, executor, runs)


def _synthesize(task: Task, progress: Optional[Progress], deadline: Optional[float],
                executor=None, runs: Optional[dict[int, list]] = None) -> SynthesisResult:
    """deadline : time.monotonic() (default: ``time_limit_s`` from now)."""
    spec = task.spec
    t0 = time.monotonic()
    deadline = t0 + spec.time_limit_s if deadline is None else deadline
    cands = spec.dof_candidates
    steps = max(1, int(np.ceil(np.log2(len(cands) + 1))))
    attempts: dict[int, Attempt] = {}

    def feasible(n: int) -> bool:
        done = len(attempts)

        def sub(frac: float, msg: str) -> None:
            if progress is not None:
                progress(min(1.0, (done + frac) / steps), msg)

        sub(0.0, f"trying dof {n}")
        count = probe_starts(task, n)
        attempts[n] = solve_inner(task, n, deadline, sub, executor=executor, with_base=task.region is not None,
                                  runs=None if runs is None else runs.setdefault(n, []), max_starts=count)
        if count < spec.max_starts and not attempts[n].feasible:
            attempts[n].reason += (f" (the probe's starts are capped at {count}: the TSLs fix "
                                   f"{-task.spare_unknowns(n)} pose components more than a {n}-joint arm has unknowns)")
        return attempts[n].feasible

    best = binary_search_order(cands, feasible)
    trace = [{"dof": a.dof, "feasible": a.feasible,
              "objective": a.evaluation["objective"] if a.evaluation else None,
              "seconds": round(a.seconds, 4), "starts": a.starts,
              "reason": None if a.feasible else a.reason} for a in attempts.values()]
    secs = time.monotonic() - t0
    if progress is not None:
        progress(1.0, "synthesis done")
    # monotone: a DoF tried (at least one start) and infeasible decides every smaller one
    floor = max((a.dof for a in attempts.values() if a.decided and not a.feasible), default=-1)
    untried = [c for c in cands if c > floor and (best is None or c < best)]
    note = f"; not tried within the time limit of {spec.time_limit_s} s: {untried}" if untried else ""
    if best is not None:
        a = attempts[best]
        found = "found " if untried else ""
        base = base_pose_at(task.spec.base_pose.rpy[:2], a.x[-4:]) if task.region is not None else None
        return SynthesisResult("succeeded", f"smallest feasible DoF {found}among {cands} is {best}{note}",
                               best, a.x, a.evaluation, trace, secs, untried, base)
    tried = sorted(a.dof for a in attempts.values() if a.decided)
    reason = (f"no DoF in {tried} gave a feasible design; at dof {tried[-1]}: {attempts[tried[-1]].reason}"
              if tried else f"no DoF was decided: the time limit cut the search at dof {sorted(attempts)}") + note
    return SynthesisResult("infeasible", reason, None, None, None, trace, secs, untried)


def refine_design(task: Task, dh: np.ndarray, theta: np.ndarray, fixed: np.ndarray) -> dict:
    """Re-optimize a design with some DH parameters held at given values.

    dh : (n, 3) [a, alpha, d]; theta : (N, n) start joint values [rad];
    fixed : (n, 3) bool, True where the DH entry is held.  The given design is the
    first start; further starts perturb nothing held.  Returns :func:`evaluate_design`'s
    dict plus ``dh`` and ``joint_values`` of the best design found.
    """
    spec = task.spec
    dh = np.asarray(dh, dtype=float)
    n = dh.shape[0]
    x0 = pack(dh, theta)
    free = np.concatenate([~np.asarray(fixed, bool).T.ravel(), np.ones(len(x0) - 3 * n, bool)])
    att = solve_inner(task, n, time.monotonic() + spec.time_limit_s, x_start=x0, free=free)
    x = att.x if att.x is not None else x0
    dh2, th2 = unpack(x, n, len(spec.task_locations))
    out = evaluate_design(task, dh2, th2)
    out["dh"] = dh2.tolist()
    out["joint_values"] = th2.tolist()
    return out
