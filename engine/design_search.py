"""A DoF is feasible when an arm *as built* does the whole job.

The four checks of a design that does the job (``result.json``'s ``checks``):
  reach      the as-built arm (catalog twists and lengths) meets every TSL's tolerances;
  clearance  at every TSL its physical geometry (link boxes, joint-module cylinders,
             tool flange) clears the obstacles by delta, the link boxes clear each other
             by delta, and the SRDF's enabled body pairs do not touch;
  torque     an H/L sequence holds every joint within its nominal torque at every TSL;
  motion     every consecutive TSL pair is joined by a planned, densely re-checked path
             (same geometry as clearance), timed within the actuator limits.

For one DoF n, :func:`search_dof` fits the catalog's twist tuples
(:func:`engine.modules.tuple_search.tuple_designs`, full poses, n = 3 or 4), pulls pose-only
starts to the grid (:func:`engine.modules.grid_pull.grid_starts`), then runs the continuous
multi-start (:func:`engine.synthesis.search.solve_inner`), and hands every design that meets
the task to :func:`check_design`: snap to the catalog and re-solve (:mod:`engine.modules.as_built`), rank
H/L, export, plan (TSL joint values re-solved by collision-aware IK where the modules
collide) and check.  The first design that passes all four makes n feasible; a design
whose snapped DH table was checked already is skipped; per DoF at most ``MAX_DESIGNS``
designs are planned, at most ``MAX_DESIGNS`` designs of the multi-start are checked (each
costs its SLSQP phases; ``MAX_ISOLATED`` where they are isolated, :func:`multi_start_cap`), and at most ``MAX_CHECKED`` designs are checked in all (a design
of the twist tuples or the grid pull rejected before planning, e.g. at a TSL where its
module housings touch, costs little).  Nothing here raises for an infeasible design: the checks say why.
"""
from __future__ import annotations

import time
from concurrent.futures import Executor
from dataclasses import dataclass, field
from typing import Callable, Optional

import numpy as np

from modsynth.engine import composition
from modsynth.engine.check_queue import CheckQueue, Settled, forward_only
from modsynth.engine.parallel import InlineExecutor
from modsynth.engine.modules.combinations import evaluate
from modsynth.engine.modules.grid_pull import grid_starts
from modsynth.engine.modules.tuple_search import tuple_designs
from modsynth.engine.modules.mapping import map_dh
from modsynth.engine.motion import task_motion as motion
from modsynth.engine.motion.planning import WALL_SLACK
from modsynth.engine.synthesis.kinematics import dh_from_rows
from modsynth.engine.synthesis.objective import pack
from modsynth.engine.synthesis.search import SynthesisResult, evaluate_design, solve_inner
from modsynth.engine.task import Task
from modsynth.engine.timings import stage, timed_iter

Progress = Callable[[float, str], None]
CHECKS = ("reach", "clearance", "torque", "motion")
MAX_DESIGNS = 8  # designs planned per DoF (a count: the same spec and seed check the same designs)
MULTI_START = "multi-start"
SOURCES = {"a design from the catalog's twist tuples": "twist tuples",  # the trace's name of each
           "a design pulled to the grid": "grid pull", "a continuous design": MULTI_START}
MAX_ISOLATED = 4  # multi-start designs checked at a DoF whose continuous designs are isolated
MAX_CHECKED = 32  # designs checked per DoF, those rejected before planning included
AS_BUILT_STARTS = 1  # the as-built re-solve of each starts from its design only
GRID_TRIALS = 8  # grid tables of re-optimized lengths tried per design (no steps 2 and 5)
GRID_STARTS = 32  # pose-only starts pulled to the grid per DoF (a count, not a time: a given
# spec and seed give the same design at any machine load) ...
GRID_FIRST = 8  # ... of which these go before the multi-start, the rest after it
#: each source's part of a DoF's progress (twist tuples, first grid starts, multi-start, other
#: grid starts), by its count of work done: batches, starts
SHARES = ((0.0, 0.35), (0.35, 0.45), (0.45, 0.9), (0.9, 1.0))


def scaled(f: Progress, lo: float, hi: float) -> Progress:
    """A stage reporter whose fraction 0..1 lands in [lo, hi] of ``f``'s."""
    return lambda frac, msg: f(lo + (hi - lo) * min(max(frac, 0.0), 1.0), msg)


def check(ok: bool, reason: str) -> dict:
    return {"ok": bool(ok), "reason": reason}


def not_proven(why: str) -> dict:
    return check(False, f"not proven: {why}")


@dataclass
class Candidate:
    """One checked design: its result.json fields, composition, artifacts and checks."""

    dof: int
    result: dict
    comp: object = None  # engine.composition.Composition, None without a continuous design
    artifacts: dict = field(default_factory=dict)
    source: str = ""  # where the design came from: twist tuples, grid pull or the multi-start
    margins_ok: bool = True  # it has the spec's margins (engine/margins.py), or none were asked

    @property
    def checks(self) -> dict:
        return self.result["checks"]

    @property
    def keys(self) -> tuple:
        """The checks of this design: the four, and ``path`` for a task with process paths."""
        return CHECKS + (("path",) if "path" in self.checks else ())

    @property
    def ok(self) -> bool:
        return all(self.checks[k]["ok"] for k in self.keys)

    @property
    def planned(self) -> bool:
        """Whether some segment of this design went to the planner."""
        segs = self.result.get("planning", {}).get("segments", [])
        return any(not (s.get("reason") or "").startswith("not planned") for s in segs)

    @property
    def score(self) -> int:
        """How many of the checks pass."""
        return sum(bool(self.checks[k]["ok"]) for k in self.keys)

    def failed_check(self) -> Optional[str]:
        """The first check that failed (one that was not proven only when none failed)."""
        bad = [k for k in self.keys if not self.checks[k]["ok"]]
        real = [k for k in bad if not self.checks[k]["reason"].startswith("not proven")]
        return (real or bad or [None])[0]

    def failed(self) -> str:
        """'check: reason' of :meth:`failed_check` ('' when all pass)."""
        k = self.failed_check()
        return f"{k}: {self.checks[k]['reason']}" if k else ""


def check_design(task: Task, syn: dict, deadline: float, progress: Progress,
                 thorough: bool = False) -> Candidate:
    """Build the continuous design ``syn`` (a succeeded synthesis result dict) from the
    catalog, plan it and run the four checks.  Planning runs only for a design that
    reaches, clears at its as-built joint values or can be re-solved, and has a
    torque-feasible sequence.  In the search (``thorough`` False) the as-built step
    spends less (:data:`AS_BUILT_STARTS`, :data:`GRID_TRIALS`) and planning stops at the
    first failed segment; ``thorough`` gives one design the whole as-built search and
    plans every segment."""
    spec = task.spec
    effort = {} if thorough else {"starts": AS_BUILT_STARTS, "grid_trials": GRID_TRIALS, "last_resort": False,
                                  "pull": False}
    comp = composition.compose_modules(task, syn, progress=scaled(progress, 0.0, 0.4), **effort)
    result = dict(syn)
    result.update(comp.result_fields())
    cand = Candidate(syn["dof"], result, comp)
    ev = comp.as_built.evaluation
    reach = check(not ev["reach_violations"], "; ".join(ev["reach_violations"]) or "every TSL within tolerance")
    if not reach["ok"] or ev["clearance_violations"] or comp.selected is None:
        result["checks"] = {
            "reach": reach,
            "clearance": (check(False, "; ".join(ev["clearance_violations"])) if ev["clearance_violations"]
                          else not_proven("the module geometry was not checked") if not reach["ok"]
                          else not_proven("the module geometry is checked with a torque-feasible sequence")),
            "torque": check(comp.selected is not None, comp.reason),
            "motion": not_proven("not planned: " + ("the as-built arm misses the task" if not reach["ok"] or
                                                     ev["clearance_violations"] else "no torque-feasible sequence"))}
        return cand
    left = deadline - time.monotonic()
    if left <= 0:
        result["checks"] = {"reach": reach, "clearance": not_proven("time limit reached"),
                            "torque": check(True, comp.reason), "motion": not_proven("time limit reached")}
        return cand
    segments = max(1, len(spec.task_locations) - 1)
    # the planner's budget is work; its wall-clock backstop (WALL_SLACK x) keeps to the time left
    budget = min(spec.planning.time_budget_s, max(0.2, left / segments / WALL_SLACK))
    out = export_and_plan(task, result, comp, scaled(progress, 0.4, 0.5), scaled(progress, 0.5, 1.0),
                          time_budget_s=budget, stop_on_failure=not thorough)
    cand.artifacts = out
    return cand


def export_and_plan(task: Task, result: dict, comp, urdf_progress: Progress, plan_progress: Progress,
                    time_budget_s: Optional[float] = None, stop_on_failure: bool = False) -> dict[str, str]:
    """Export ``comp``'s sequence and plan it: result.json's ``as_built``/``modules``/
    ``planning``/``checks`` fields (updated in ``result``) and the artifacts (returned).

    The planner checks the exported arm's geometry (link boxes, module cylinders, the
    SRDF's enabled pairs); its joint speeds are the selection's.  When planning re-solves
    a TSL's joint values, the SRDF's ``tsl_k`` states are rewritten with the planned
    ones, and the checks are made at the planned values.
    """
    spec = task.spec
    result.update(comp.result_fields())
    with stage("export"):
        pairs = composition.disabled_pairs(task, comp)  # one sampling for the SRDF and the planner
    artifacts = composition.export_artifacts(task, comp, progress=urdf_progress, pairs=pairs)
    built, m = result["as_built"], comp.as_built.mapping
    attachments = motion.module_attachments(m, comp.exported, comp.catalog, spec.link_width)
    self_pairs = motion.module_self_pairs(task, m, comp.exported, comp.catalog, pairs)
    with stage("planning"):
        result["planning"], artifacts["paths.json"] = motion.run_stage(
            task, dh_from_rows(built["dh"]), built["joint_values"], units=comp.selected,
            attachments=attachments, self_pairs=self_pairs, progress=plan_progress,
            time_budget_s=time_budget_s, stop_on_failure=stop_on_failure, dynamics=motion.arm_dynamics(task, comp))
    planned = result["planning"]["joint_values"]
    with stage("checks"):
        if planned != built["joint_values"]:
            artifacts["robot.srdf"] = composition.export_srdf(task, comp, planned, pairs)
        composition.add_path_energies(task, comp, result["modules"], artifacts["paths.json"])
        result["checks"] = final_checks(task, result, comp, motion.make_validator(
            task, m.dh, attachments, self_pairs))
    return artifacts


def final_checks(task: Task, result: dict, comp, validator) -> dict:
    """The four checks at the planned TSL joint values of an exported, planned design.

    validator : the :class:`engine.motion.validity.StateValidator` of the exported arm's whole
    geometry (modules and the SRDF's enabled pairs)."""
    spec = task.spec
    m = comp.as_built.mapping
    Q = np.asarray(result["planning"]["joint_values"], dtype=float)
    ev = evaluate_design(task, m.dh, Q)
    clear = list(ev["clearance_violations"])
    clear += [f"{task.row_name(k)}: {validator.clearance(q).describe(validator.margin)}"
              for k, q in enumerate(Q) if not validator.is_valid(q)]
    held = evaluate(m, comp.exported, comp.catalog, Q, task.base, spec.link_width, spec.payload_kg, task.wrenches)
    torque = (f"{comp.exported}: peak torque ratio {held.peak_torque_ratio:.3f} at the planned TSL joint values"
              + (" (the path samples' under their wrench)" if task.layout is not None else "")
              + ("" if comp.selected else "; no sequence is within the nominal torques"))
    segs = result["planning"]["segments"]
    moves = [s for s in segs if s.get("kind") != "follow"]
    failed = [f"segment {s['from']}->{s['to']}: {s['reason']}" for s in moves if not s["ok"]]
    out = {"reach": check(not ev["reach_violations"], "; ".join(ev["reach_violations"]) or
                           "every TSL within tolerance at the planned joint values"),
            "clearance": check(not clear, "; ".join(clear) or
                               "link boxes and module geometry clear by delta at every TSL; no SRDF pair touches"),
            "torque": check(comp.selected is not None and held.feasible, torque),
            "motion": check(not failed, "; ".join(failed) or
                            f"{len(moves)} segments planned, densely re-checked and timed"
                            + "".join(f"; segment {s['from']}->{s['to']} ends at TSL {s['returns_to']}'s joint values"
                                      for s in moves if "returns_to" in s))}
    if task.layout is not None:  # the process paths: each followed in order (engine/motion/follow.py)
        out["path"] = path_check(task, [s for s in segs if s.get("kind") == "follow"])
    return out


def path_check(task: Task, followed: list[dict]) -> dict:
    """result.json's ``path`` check: every path followed in order within its tolerances,
    continuously, clear and within the nominal torques under its wrench (its followed segment)."""
    bad = [f"path {s['path']}: {s['reason']}" for s in followed if not s["ok"]]
    missing = [p for p in range(len(task.layout.paths)) if p not in {s["path"] for s in followed}]
    bad += [f"path {p}: not followed" for p in missing]
    return check(not bad, "; ".join(bad) or (
        f"{len(followed)} path(s) followed: every pose in order within its tolerance, joint steps of at most 1 deg, "
        "clear by delta, within the nominal torques under the process wrench"))


@dataclass
class DofOutcome:
    """The search at one DoF: the designs checked and the accepted one (if any)."""

    dof: int
    candidates: list[Candidate]
    starts: int = 0
    seconds: float = 0.0
    reason: str = ""  # why no design was accepted
    objective: Optional[float] = None
    max_multi: int = MAX_DESIGNS  # multi-start designs checked at most (:func:`multi_start_cap`)
    sources: list[str] = field(default_factory=list)  # the design sources run, in order

    @property
    def accepted(self) -> Optional[Candidate]:
        """The first design that does the job with the margins, else the first that does it."""
        ok = [c for c in self.candidates if c.ok]
        return next((c for c in ok if c.margins_ok), ok[0] if ok else None)

    @property
    def settled(self) -> bool:
        """Whether a design does the job with the margins (the search of this DoF may stop)."""
        return any(c.ok and c.margins_ok for c in self.candidates)

    @property
    def feasible(self) -> bool:
        return self.accepted is not None

    @property
    def grid_pull_barren(self) -> bool:
        """Whether the grid pull ran here and none of its designs was checked."""
        return "grid_pull" in self.sources and not any(c.source == SOURCES["a design pulled to the grid"]
                                                       for c in self.candidates)

    @property
    def spent(self) -> bool:
        """Whether the design counts are used up (module doc)."""
        return (sum(c.planned for c in self.candidates) >= MAX_DESIGNS
                or sum(c.source == MULTI_START for c in self.candidates) >= self.max_multi
                or len(self.candidates) >= MAX_CHECKED)

    def trace(self) -> dict:
        """The entry of result.json's ``search`` for this DoF."""
        best = max(self.candidates, key=lambda c: c.score, default=None)
        failed = None if self.feasible or best is None else best.failed_check()
        return {"dof": self.dof, "feasible": self.feasible, "objective": self.objective,
                "seconds": round(self.seconds, 4), "starts": self.starts,
                "designs_checked": len(self.candidates),
                "designs": [{"source": c.source, "checks_passed": c.score, "failed": c.failed() or None}
                            for c in self.candidates],
                "failed_check": failed if self.candidates else ("reach" if not self.feasible else None),
                "reason": None if self.feasible else self.reason}


def search_dof(task: Task, n: int, deadline: float, progress: Progress,
               executor: Optional[Executor] = None, out: Optional[DofOutcome] = None,
               grid_first: bool = True, runs: Optional[list] = None) -> DofOutcome:
    """Search DoF n for a design that does the job (module doc).

    out : the outcome to fill (its designs are there as they are checked); grid_first :
    the first ``GRID_FIRST`` grid-pull starts go before the multi-start (False: all after
    it; :func:`engine.pipeline._ladder` sets it where the grid pull yielded nothing at a
    lower DoF); runs : the binary search's start results at n, reused (:func:`solve_inner`).

    executor : where the designs are checked (:mod:`engine.parallel`; None: inline).  The
    designs are generated here, in order, and checked up to one per worker at once while
    the next ones are generated; the checks are taken in the order of generation, so the
    designs checked and the one accepted are the same on any number of workers."""
    spec = task.spec
    t0 = time.monotonic()
    cat = task.catalog
    seen: set[bytes] = set()
    out = out if out is not None else DofOutcome(n, [])
    out.max_multi = multi_start_cap(task, n)
    progress = forward_only(progress)  # a check settles at the fraction it was submitted at
    checks = CheckQueue(task, n, deadline, progress, out, executor or InlineExecutor(), check_design)
    frac = [0.0]

    def synth_progress(f: float, msg: str) -> None:
        frac[0] = f
        progress(f, msg)

    def on_feasible(x: np.ndarray, ev: dict, start: int = -1, what: str = "a continuous design") -> Optional[bool]:
        syn = SynthesisResult("succeeded", f"{what} at dof {n}", n, x, ev).to_dict()
        key = np.round(map_dh(dh_from_rows(syn["dh"]), cat, spec.bounds).dh, 9).tobytes()
        if key in seen:
            return False
        seen.add(key)
        return checks.submit(syn, SOURCES[what], start, frac[0])

    # first the catalog twist tuples (full poses, n = 3 or 4), then the first grid designs
    # (pose-only starts pulled to the grid; the generators are lazy), then the continuous
    # multi-start, whose designs the as-built step pulls and rounds, then the other grid starts
    def share(lo: float, hi: float) -> Progress:  # a source's part of this DoF's progress; then the ended checks
        return lambda f, msg: (synth_progress(lo + (hi - lo) * min(max(f, 0.0), 1.0), msg), checks.poll())

    def tuples():
        at = share(*SHARES[0])
        return tuple_designs(task, n, deadline, executor=checks.executor,
                             progress=lambda f, msg: at(f, f"dof {n}: {msg}"))

    def grid(lo: int, hi: int, part: tuple[float, float]):
        at = share(*part)
        return lambda: grid_starts(task, n, deadline, hi, checks.executor, first=lo, progress=lambda f: at(
            f, f"dof {n}: {lo + round(f * (hi - lo))}/{GRID_STARTS} grid-pull starts"))

    pulled, first = "a design pulled to the grid", GRID_FIRST if grid_first else 0  # starts before the multi-start
    sources = [("twist_tuples", tuples, "a design from the catalog's twist tuples")]
    sources += [("grid_pull", grid(0, first, SHARES[1]), pulled)] if first else []
    sources += [("multi_start", None, "a continuous design"), ("grid_pull", grid(first, GRID_STARTS, SHARES[3]), pulled)]
    att, multi_settled = None, False
    for name, designs, what in sources:
        out.sources.append(name)
        try:
            if designs is None:  # the multi-start (with the first grid starts' progress share when they wait)
                with stage(name):
                    att = solve_inner(task, n, deadline, share(SHARES[2 if first else 1][0], SHARES[2][1]), runs=runs,
                                      on_feasible=on_feasible, executor=None if checks.inline else checks.executor)
            else:
                for table, theta, ev in timed_iter(name, designs()):
                    progress(frac[0], f"dof {n}: {what}")
                    if on_feasible(pack(table, theta), ev, what=what) is not False:
                        break
        except Settled:  # a check taken between the source's steps settled the DoF
            multi_settled = designs is None
        checks.drain()
        if out.settled or out.spent:
            break
    if att is not None or multi_settled:
        out.starts = checks.last_start + 1 if checks.stopped else att.starts
        out.objective = (out.accepted.result["objective"] if out.feasible else
                         att.evaluation["objective"] if att is not None and att.evaluation else None)
    out.seconds = time.monotonic() - t0
    return out if out.feasible else _finish(out, spec, deadline, att)


def multi_start_cap(task: Task, n: int) -> int:
    """Multi-start designs checked at DoF n: ``MAX_DESIGNS``, or ``MAX_ISOLATED`` where the
    continuous designs are isolated points (:meth:`Task.spare_unknowns` <= 0): such a design has
    no freedom left to absorb the rounding to the catalog, so its as-built arm rarely meets
    the task (on the bench's 6-pose tasks at 4 joints, 1 of 44 did, the 4th of its DoF)."""
    spare = task.spare_unknowns(n)  # None with process paths: the count says nothing there
    return MAX_ISOLATED if spare is not None and spare <= 0 else MAX_DESIGNS


def _finish(out: DofOutcome, spec, deadline: float, att=None) -> DofOutcome:
    """``out``'s reason when no design was accepted."""
    if out.candidates:
        best = max(out.candidates, key=lambda c: c.score)
        out.reason = f"{len(out.candidates)} design(s) checked as built, none does the job; best: {best.failed()}"
    else:
        out.reason = f"reach: {att.reason}" if att is not None else "reach: no design found"
    if time.monotonic() > deadline:
        out.reason += f" (time limit of {spec.time_limit_s} s reached)"
    return out
