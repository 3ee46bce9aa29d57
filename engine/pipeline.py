"""The design pipeline: the DoF search over designs that do the whole job, then the
H/L selection by energy when asked.

Pure orchestration of the stage modules (:mod:`engine.design_search` checks each
design: synthesis -> as-built modules -> urdf/bom -> planning); no FastAPI, no
SQLAlchemy.  The CLI and the queue worker both call :func:`run_design`.
"""
from __future__ import annotations

import copy
import time
from dataclasses import dataclass, field
from typing import Callable, Optional

from threadpoolctl import threadpool_limits

from modsynth.engine import candidates, composition, margins, timelimit, timings
from modsynth.engine.parallel import InlineExecutor, executor_for
from modsynth.engine.motion import preload as preload_timing
from modsynth.engine.precheck import refusal
from modsynth.engine.design_search import DofOutcome, check, export_and_plan, not_proven, scaled, search_dof
from modsynth.engine.spec import TaskSpec
from modsynth.engine.synthesis.search import synthesize
from modsynth.engine.export.names import spec_artifacts
from modsynth.engine.task import Task, placed, prepare_task

# progress(stage, fraction in [0, 1] of that stage, message)
ProgressFn = Callable[[str, float, str], None]
CancelFn = Callable[[], bool]

#: "search": the DoF search, each design synthesized, built, exported and planned;
#: "planning": the reported design's last step, its re-plan for the H/L choice by energy
#: when asked (else only the closing report)
STAGES = ("search", "planning")
#: each stage's share of a design job's overall progress: "planning" is the closing report
#: (or the energy re-plan), the search is the job
STAGE_SHARES = (0.95, 0.05)
LADDER_FIRST = 0.6  # of the buildable search's progress: the first DoF tried (module doc of ladder_span)
SYNTHESIS_SHARE = 0.2  # of the "search" stage: the continuous binary search


class Cancelled(Exception):
    """Raised between (or inside) stages when the caller asked to stop."""


@dataclass
class DesignOutput:
    """What a design run produces.

    result : the ``result.json`` document (status "succeeded" | "infeasible").
    artifacts : file name -> text content (``robot.urdf``, ``robot.srdf``, ``bom.json``, ``bom.csv``,
        ``paths.json``), only for the stages that ran.
    """

    result: dict
    artifacts: dict[str, str] = field(default_factory=dict)


def run_design(spec: TaskSpec, progress: Optional[ProgressFn] = None,
               should_cancel: Optional[CancelFn] = None, task: Optional[Task] = None,
               started: Optional[float] = None, reserve_s: float = 0.0) -> DesignOutput:
    """Run every stage on ``spec`` with single-threaded BLAS (see
    :func:`engine.synthesis.search.synthesize`): the stages' matrices are small.

    task : ``spec`` prepared (:func:`engine.task.prepare_task`) when the caller needs it
    afterwards too (the CLI draws the views from it); else it is prepared here.  It stays
    with the caller: its FCL objects do not pickle, and a worker's attempt returns the
    output across a process boundary.  started : when the job started (time.monotonic(),
    e.g. the CLI's process start; default now): ``time_limit_s`` counts from there, and
    a hard deadline (:mod:`engine.timelimit`) ends the run past it wherever it is.
    reserve_s : seconds of the limit kept for the caller's work after the run (the CLI's
    viewer and plots): the stages' deadline is that much earlier."""
    t0 = time.monotonic() if started is None else started
    limit = max(0.0, spec.time_limit_s - reserve_s)
    state = _Progress()
    with threadpool_limits(limits=1), timings.clock() as clock:
        try:
            with timelimit.hard_deadline(timelimit.hard_deadline_of(t0, limit)):
                out = _run_design(spec, progress, should_cancel, task, t0, t0 + limit, state)
        except timelimit.TimeLimitExceeded:
            out = _timed_out(spec, state, t0)
        out.result["stage_seconds"] = clock.rounded(clock.seconds)
        out.result["worker_stage_seconds"] = clock.rounded(clock.workers)
    out.artifacts = spec_artifacts(spec, out.artifacts)  # the spec's name_prefix (engine/export/names.py)
    return out


@dataclass
class _Progress:
    """How far a run got (what :func:`_timed_out` reports at the hard deadline)."""

    syn: Optional[dict] = None
    ladder: list = field(default_factory=list)
    outcomes: dict = field(default_factory=dict)
    runs: dict = field(default_factory=dict)  # the binary search's start results by DoF (solve_inner's runs)


def _timed_out(spec: TaskSpec, state: _Progress, t0: float) -> DesignOutput:
    """The infeasible result of a run stopped at its hard deadline: the DoFs decided, the
    best design checked so far (without artifacts: there is no time to export it)."""
    limit = f"the time limit of {spec.time_limit_s} s was reached"
    syn, outcomes = state.syn, state.outcomes
    if syn is None or syn["status"] != "succeeded":
        result = {"status": "infeasible", "dof": None, "dh": None, "joint_values": None, "objective": None,
                  "tsl_errors": None, "min_obstacle_clearance": None, "min_self_clearance": None, "search": [],
                  "untried_dof": list(spec.dof_candidates),
                  "reason": f"{limit} during the continuous synthesis: no DoF was decided; not tried: "
                            f"{list(spec.dof_candidates)}"}
    else:
        tried = [c for o in outcomes.values() for c in o.candidates]
        best = max(tried, key=lambda c: (c.score, -c.dof)) if tried else None
        result = dict(best.result) if best is not None else dict(syn)
        untried = [n for n in state.ladder if n not in outcomes or not outcomes[n].candidates]
        why = "; ".join(f"dof {n}: {o.reason or (str(len(o.candidates)) + ' design(s) checked')}"
                        for n, o in outcomes.items() if o.candidates)
        result.update(status="infeasible", search=syn["search"], untried_dof=untried, reason=(
            f"{limit} during the buildable search (the continuous synthesis found dof {syn['dof']})"
            + (f"; {why}" if why else "") + f"; not decided: {untried}"))
        if syn.get("base_pose") is not None:  # its designs stand on the base chosen in base_region
            result["base_pose"] = syn["base_pose"]
    result["checks"] = result.get("checks") or {k: not_proven(limit) for k in ("reach", "clearance", "torque",
                                                                             "motion")}
    result.update(seconds=time.monotonic() - t0, buildable_search=[o.trace() for o in outcomes.values()],
                  timed_out=True)
    return DesignOutput(result)


def _run_design(spec: TaskSpec, progress: Optional[ProgressFn], should_cancel: Optional[CancelFn],
                task: Optional[Task], t0: float, deadline: float, state: _Progress) -> DesignOutput:
    """The paper's binary search for the smallest DoF with a continuous design, then the
    whole-job search upward from it, then the selection by energy when asked.

    1. :func:`engine.synthesis.search.synthesize`: the binary search over ``dof_candidates`` on
       the continuous relaxation (feasibility there is monotone in the DoF; the whole
       job's is not: a larger arm is heavier, so torque can fail above and pass below).
       It gives n0, below which no arm reaches the task (``search``).
    2. For n = n0, n0 + 1, ... among the candidates: :func:`engine.design_search.search_dof`
       until a design does the job (``buildable_search``, one entry per DoF).
    ``status`` is "succeeded" only when every check (reach, clearance, torque, motion)
    holds for the reported arm as built; otherwise "infeasible", the reason naming the
    check that failed at each DoF tried and the candidates left untried, with the best
    attempt's fields and artifacts.  ``time_limit_s`` bounds both phases and the energy
    re-plan (skipped, and said so, when no time is left).  The spec is prepared once
    (:func:`engine.task.prepare_task`, its scene built) and every stage takes that task.
    """
    def report(stage: str) -> Callable[[float, str], None]:
        def f(frac: float, msg: str) -> None:
            if should_cancel is not None and should_cancel():
                raise Cancelled(f"cancelled during {stage}")
            if progress is not None:
                progress(stage, frac, msg)
        return f

    with timings.stage("prepare"):
        task = task if task is not None else prepare_task(spec)
    search = report("search")
    with timings.stage("precheck"):
        refused = refusal(task)
    if refused is not None:
        return _refused(refused, time.monotonic() - t0, report("planning"))
    preload_timing()  # before the workers fork (engine/motion/__init__.py)
    outcomes: dict[int, DofOutcome] = state.outcomes
    with executor_for({"task": task}) as executor:  # the probes' starts, then the designs' checks
        with timings.stage("synthesis"):
            syn = synthesize(task, progress=scaled(search, 0.0, SYNTHESIS_SHARE), deadline=deadline,
                             executor=None if isinstance(executor, InlineExecutor) else executor,
                             runs=state.runs if task.region is None else None).to_dict()
        state.syn = syn
        if syn["status"] != "succeeded":
            syn["checks"] = {"reach": check(False, syn["reason"]), "clearance": not_proven("no design"),
                             "torque": not_proven("no design"), "motion": not_proven("no design")}
            syn["buildable_search"], syn["untried_dof"] = [], syn.get("untried_dof", [])
            report("planning")(1.0, "infeasible")
            return DesignOutput(syn)
        ladder = state.ladder = [n for n in spec.dof_candidates if n >= syn["dof"]]
        if task.region is None:
            _ladder(task, ladder, deadline, search, executor, outcomes, state.runs)
    if task.region is not None:  # the base stands where the synthesis put it: the workers inherit that task
        task = placed(task, syn["base_pose"])
        with executor_for({"task": task}) as executor:
            _ladder(task, ladder, deadline, search, executor, outcomes)
    search(1.0, "search done")
    untried = list(syn.get("untried_dof", [])) + [n for n in ladder if n not in outcomes and
                                                   not any(o.feasible for o in outcomes.values())]
    won = next((o.accepted for o in outcomes.values() if o.feasible), None)
    if won is not None:
        out = DesignOutput(won.result, won.artifacts)
        out.result.update(status="succeeded", reason=(
            f"{won.dof} DoF: the smallest DoF whose as-built arm does the job (reach, clearance, torque, "
            f"motion{', path' if task.layout is not None else ''}); {_below(spec.dof_candidates, syn)} (binary search over {spec.dof_candidates})"
            + (f"; not tried within the time limit of {spec.time_limit_s} s: "
               f"{untried}, so minimality is not proven" if untried else "")))
    else:
        out = _best_attempt(task, syn, outcomes, untried)
    out.result.update(search=syn["search"], seconds=time.monotonic() - t0, untried_dof=untried,
                      buildable_search=[o.trace() for o in outcomes.values()])
    if won is not None and spec.selection == "energy":
        with timings.stage("energy_selection"):
            select_by_energy(task, out.result, won.comp, out, report("planning"), deadline)
    if spec.base_region is not None:
        out.result["base_pose"] = syn["base_pose"]  # the base chosen in the region (the URDF's base_mount)
    if task.layout is not None:  # which row of joint_values, tsl_errors, ... is which TSL or path pose
        out.result["task_sequence"] = task.layout.describe()
        out.result["path_samples"] = [{"path": pr.path, "poses": list(pr.poses), **pr.skipped}
                                      for pr in task.layout.path_rows]
    out.result["margins"] = margins.report(task, out.result)  # engine/margins.py
    out.result["candidates"] = candidates.table(outcomes, won)  # engine/candidates.py
    report("planning")(1.0, out.result["status"])
    return out


def _ladder(task: Task, ladder: list[int], deadline: float, search, executor, outcomes: dict,
            runs: Optional[dict[int, list]] = None) -> None:
    """The buildable search: n = n0, n0 + 1, ... until a design does the job (fills outcomes).

    Once the grid pull's first starts ran at a DoF and yielded no design, the next DoFs
    run the multi-start before the grid pull (on the bench's tasks of 5 and 6 full poses
    at 4 to 6 joints, the grid pull gave 2 designs in 46 s; on position tasks it gives most
    designs, at the first DoF).  The choice follows the designs found, not the clock."""
    grid_first = True
    for i, n in enumerate(ladder):
        if time.monotonic() >= deadline:
            break
        lo, hi = ladder_span(i, len(ladder))
        within = scaled(search, SYNTHESIS_SHARE + (1 - SYNTHESIS_SHARE) * lo,
                        SYNTHESIS_SHARE + (1 - SYNTHESIS_SHARE) * hi)
        outcomes[n] = DofOutcome(n, [])  # filled as designs are checked (the hard deadline reads it)
        outcomes[n] = search_dof(task, n, deadline, within, executor, outcomes[n], grid_first,
                                 None if runs is None else runs.setdefault(n, []))
        if outcomes[n].feasible:
            break
        grid_first = grid_first and not outcomes[n].grid_pull_barren


def ladder_span(i: int, count: int, first: float = LADDER_FIRST) -> tuple[float, float]:
    """The part [lo, hi] of the buildable search's progress that DoF ``i`` of a ladder of
    ``count`` gets: ``first`` of what is left, the last one all of it.  Most tasks end at
    the first DoF tried (11 of the bench's 13), so an equal split left the progress below
    a quarter until the jump to the end (an ETA 5-17 times the time left)."""
    left = (1.0 - first) ** i
    return 1.0 - left, 1.0 if i == count - 1 else 1.0 - left * (1.0 - first)


def _refused(refused, seconds: float, done: Callable[[float, str], None]) -> DesignOutput:
    """The infeasible result of a task that a bound refuses before any search
    (:mod:`engine.precheck`): the failing check says why, the others are not proven."""
    checks = {k: not_proven(f"the task was refused before any search: {refused.check} fails")
              for k in ("reach", "clearance", "torque", "motion")}
    checks[refused.check] = check(False, refused.reason)
    result = {"status": "infeasible", "reason": f"refused before any search: {refused.reason}", "dof": None,
              "dh": None, "joint_values": None, "objective": None, "tsl_errors": None,
              "min_obstacle_clearance": None, "min_self_clearance": None, "search": [], "seconds": seconds,
              "untried_dof": [], "buildable_search": [], "checks": checks, "refused": refused.check}
    done(1.0, "infeasible")
    return DesignOutput(result)


def _below(candidates: list[int], syn: dict) -> str:
    """What the continuous binary search decided below its DoF: only the candidates it
    tried (the time limit may have cut it before the smaller ones)."""
    cut = set(syn.get("untried_dof", []))
    below = [n for n in candidates if n < syn["dof"]]
    if not cut & set(below):
        return f"no continuous design exists below {syn['dof']}"
    decided = [n for n in below if n not in cut]
    return f"no continuous design exists at {decided}" if decided else "no smaller DoF was decided"


def _best_attempt(task: Task, syn: dict, outcomes: dict[int, DofOutcome],
                  untried: list[int]) -> DesignOutput:
    """The infeasible result: the attempt that passed the most checks (the smaller DoF on
    ties), with its artifacts (exported here when its planning did not run); the
    continuous design of the synthesis when no design was checked."""
    spec = task.spec
    tried = [c for o in outcomes.values() for c in o.candidates]
    why = "; ".join(f"dof {n}: {o.reason}" for n, o in outcomes.items())
    below = [n for n in spec.dof_candidates if n < syn["dof"] and n not in syn.get("untried_dof", [])]
    reason = ((f"no DoF in {list(outcomes)} gives an arm that does the job as built" if outcomes else
               "no design was checked as built") + f" (the continuous synthesis found dof {syn['dof']}"
              + (f"; none of {below} has a continuous design)" if below else ")") + (f"; {why}" if why else ""))
    if untried:
        reason += f"; not tried within the time limit of {spec.time_limit_s} s: {untried}"
    if not tried:
        syn["checks"] = {"reach": not_proven("the as-built arm was not checked"),
                         "clearance": not_proven("not checked"), "torque": not_proven("not checked"),
                         "motion": not_proven("not checked")}
        syn.update(status="infeasible", reason=reason)
        return DesignOutput(syn)
    best = max(tried, key=lambda c: (c.score, -c.dof))
    if not best.artifacts:
        best.artifacts = composition.export_artifacts(task, best.comp)
    best.result.update(status="infeasible", reason=reason)
    return DesignOutput(best.result, best.artifacts)


def select_by_energy(task: Task, result: dict, comp, out: DesignOutput,
                      progress: Callable[[float, str], None], deadline: float = float("inf")) -> None:
    """``spec.selection == "energy"``: select the torque-feasible sequence with the least
    work against gravity along the path planned for the mass-ranked one.  When that is
    another sequence, its URDF/BOM/SRDF are written and it is re-planned (its module
    geometry and speeds differ), and the energies are reported along its own path; if
    that re-plan fails where the first plan succeeded, the first sequence is kept.  No
    selection by energy without a torque-feasible sequence or without a complete first
    plan (the energies would cover part of the motion); ``modules.energy_selection``
    says which happened."""
    spec = task.spec
    mods = result["modules"]
    energies = {c["variants"]: c["energy_j"] for c in mods["combinations"]}
    record = {"first_planned_for": comp.selected, "energies_j": energies, "selected": comp.selected,
              "replanned": False}
    pick = composition.least_energy(mods["combinations"])
    if pick is None or not result["planning"]["ok"]:
        record["reason"] = ("no torque-feasible sequence to select by energy" if pick is None else
                            "not selected by energy: the first plan is incomplete, so the energies cover "
                            "part of the motion; the mass ranking stands")
        mods["energy_selection"] = record
        progress(1.0, record["reason"])
        return
    first = comp.selected
    why = (f"{pick['variants']}: least energy along the planned path ({pick['energy_j']:.3f} J, "
           f"{pick['mass_kg']:.3f} kg) of the torque-feasible sequences; energies along the path "
           f"planned for {first} (the lightest)")
    new = composition.reselect(task, comp, pick["variants"], why)
    if pick["variants"] == first:
        mods.update(reason=new.reason, ranking=composition.RANKING["energy"])
    elif time.monotonic() >= deadline:
        record["reason"] = (f"{pick['variants']} has the least energy, but the time limit of {spec.time_limit_s} s "
                            f"left no time to re-plan it; {first} is kept")
        pick = {"variants": first}
    else:
        progress(0.0, f"re-planning for {pick['variants']} (least energy)")
        kept = copy.deepcopy(result), dict(out.artifacts)
        out.artifacts = export_and_plan(task, result, new, scaled(progress, 0.0, 0.5), scaled(progress, 0.5, 1.0))
        failed = [f"{k}: {c['reason']}" for k, c in result["checks"].items() if not c["ok"]]
        if failed:  # keep the sequence that does the job
            result.clear()
            result.update(kept[0])
            out.artifacts.clear()
            out.artifacts.update(kept[1])
            record["reason"] = (f"{pick['variants']} has the least energy but its re-plan failed "
                                f"({'; '.join(failed)}); {first} is kept")
            pick = {"variants": first}
        record["replanned"] = True
    record["selected"] = pick["variants"]
    result["modules"]["energy_selection"] = record
    progress(1.0, f"selected {pick['variants']} by energy")
