"""The design pipeline: spec -> synthesis -> modules -> urdf/bom -> planning.

Pure orchestration of the stage modules; no FastAPI, no SQLAlchemy.  The CLI and the
queue worker both call :func:`run_design`.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Callable, Optional

from threadpoolctl import threadpool_limits

from service.spec import TaskSpec

# progress(stage, fraction in [0, 1] of that stage, message)
ProgressFn = Callable[[str, float, str], None]
CancelFn = Callable[[], bool]

STAGES = ("synthesis", "modules", "urdf", "planning")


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
               should_cancel: Optional[CancelFn] = None) -> DesignOutput:
    """Run every stage on ``spec`` with single-threaded BLAS (see
    :func:`worker.synthesis.synthesize`): the stages' matrices are small."""
    with threadpool_limits(limits=1):
        return _run_design(spec, progress, should_cancel)


def _run_design(spec: TaskSpec, progress: Optional[ProgressFn],
                should_cancel: Optional[CancelFn]) -> DesignOutput:
    """Run every stage on ``spec``; later stages run only on a feasible design.

    ``status`` is "succeeded" only when the as-built (catalog) arm does the task: when
    the minimal continuous design cannot be built, larger DoFs are searched
    (:func:`_buildable_search`); artifacts are still written for the reported design.
    """
    from worker import composition, synthesis

    def report(stage: str) -> Callable[[float, str], None]:
        def f(frac: float, msg: str) -> None:
            if should_cancel is not None and should_cancel():
                raise Cancelled(f"cancelled during {stage}")
            if progress is not None:
                progress(stage, frac, msg)
        return f

    deadline = time.monotonic() + spec.time_limit_s  # synthesis and the buildable search share it
    syn = synthesis.synthesize(spec, progress=report("synthesis"))
    result = syn.to_dict()
    out = DesignOutput(result=result)
    if result["status"] != "succeeded":
        return out
    # the first as-built check is the first fifth of "modules"; a buildable search, when
    # needed, the rest, so that the stage and the overall progress never go back
    comp = composition.compose_modules(spec, result, progress=scaled(report("modules"), 0.0, 0.2))
    if comp.as_built.feasible:
        report("modules")(1.0, comp.reason)
    else:
        result, comp = _buildable_search(spec, result, comp, scaled(report("modules"), 0.2, 1.0), deadline)
        out.result = result
    by_energy = spec.selection == "energy"
    _export_and_plan(spec, result, comp, out, report("urdf"),
                     scaled(report("planning"), 0.0, 0.5 if by_energy else 1.0))
    if by_energy:
        _select_by_energy(spec, result, comp, out, scaled(report("planning"), 0.5, 1.0))
    return out


def _export_and_plan(spec: TaskSpec, result: dict, comp, out: DesignOutput,
                     urdf_progress: Callable[[float, str], None],
                     plan_progress: Callable[[float, str], None]) -> None:
    """The urdf and planning stages for ``comp``'s exported sequence: result.json's
    ``as_built``/``modules``/``planning`` fields and every artifact, energies included.

    The planner checks the exported arm's geometry (link boxes, module cylinders, the
    SRDF's enabled pairs); its joint speeds are the selection's (Heavy speeds on every
    joint when nothing is selected).  When planning re-solves a TSL's joint values, the
    SRDF's ``tsl_k`` states are rewritten with the planned ones.
    """
    from worker import composition, motion
    from worker.kinematics import dh_from_rows

    result.update(comp.result_fields())
    pairs = composition.disabled_pairs(spec, comp)  # one sampling for the SRDF and the planner
    out.artifacts.update(composition.export_artifacts(spec, comp, progress=urdf_progress, pairs=pairs))
    built, m = result["as_built"], comp.as_built.mapping
    result["planning"], out.artifacts["paths.json"] = motion.run_stage(
        spec, dh_from_rows(built["dh"]), built["joint_values"], units=comp.selected,
        attachments=motion.module_attachments(m, comp.exported, comp.catalog, spec.link_width),
        self_pairs=motion.module_self_pairs(spec, m, comp.exported, comp.catalog, pairs),
        progress=plan_progress)
    planned = result["planning"]["joint_values"]
    if planned != built["joint_values"]:
        out.artifacts["robot.srdf"] = composition.export_srdf(spec, comp, planned, pairs)
    composition.add_path_energies(spec, comp, result["modules"], out.artifacts["paths.json"])


def _select_by_energy(spec: TaskSpec, result: dict, comp, out: DesignOutput,
                      progress: Callable[[float, str], None]) -> None:
    """``spec.selection == "energy"``: select the torque-feasible sequence with the least
    work against gravity along the path planned for the mass-ranked one.  When that is
    another sequence, its URDF/BOM/SRDF are written and it is re-planned (its module
    geometry and speeds differ), and the energies are reported along its own path; if
    that re-plan fails where the first plan succeeded, the first sequence is kept.  No
    selection by energy without a torque-feasible sequence or without a complete first
    plan (the energies would cover part of the motion); ``modules.energy_selection``
    says which happened."""
    import copy

    from worker import composition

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
    new = composition.reselect(spec, comp, pick["variants"], why)
    if pick["variants"] == first:
        mods.update(reason=new.reason, ranking=composition.RANKING["energy"])
    else:
        progress(0.0, f"re-planning for {pick['variants']} (least energy)")
        kept = copy.deepcopy(result), dict(out.artifacts)
        _export_and_plan(spec, result, new, out, scaled(progress, 0.0, 0.5), scaled(progress, 0.5, 1.0))
        if not result["planning"]["ok"]:  # keep the sequence whose motion is planned
            failed = [s["reason"] for s in result["planning"]["segments"] if not s["ok"]]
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


def scaled(f: Callable[[float, str], None], lo: float, hi: float) -> Callable[[float, str], None]:
    """A stage reporter whose fraction 0..1 lands in [lo, hi] of ``f``'s."""
    return lambda frac, msg: f(lo + (hi - lo) * min(max(frac, 0.0), 1.0), msg)


def _buildable_search(spec: TaskSpec, result: dict, comp, report: Callable[[float, str], None],
                      deadline: float):
    """The smallest DoF above ``result["dof"]`` whose as-built (catalog) arm does the task.

    Snapping the twists to 10/30 deg and the lengths to the catalog removes freedom, so a
    continuous design that is feasible may have no buildable twin at the same DoF (e.g.
    full-pose tasks, where the snapped arm is overdetermined).  Binary search over the
    larger candidates with the predicate "synthesis feasible and as-built feasible".
    Returns (result dict, composition) of the design to report: the smallest buildable
    one, else the original with status "infeasible" and the reason.  Every synthesis
    run gets what is left of ``deadline`` (``time.monotonic()`` seconds).  ``report``
    (fraction, message) covers the whole search: step s of at most ceil(log2(C + 1))
    binary-search steps over C candidates is [s, s + 1] of that count, its synthesis the
    first 80 % of the step and its as-built check the rest.
    """
    from worker import composition, synthesis

    first = result["dof"]
    tried = [{"dof": first, "synthesis_feasible": True, "as_built_feasible": False,
              "reason": "; ".join(comp.as_built.evaluation["violations"])}]
    found: dict[int, tuple] = {}
    larger = [n for n in spec.dof_candidates if n > first]
    steps = max(1, math.ceil(math.log2(len(larger) + 1)))

    def buildable(n: int) -> bool:
        step = len(tried) - 1
        within = scaled(report, step / steps, (step + 1) / steps)

        def labelled(frac: float, msg: str) -> None:
            within(frac, f"buildable search, dof {n}: {msg}")
        left = deadline - time.monotonic()
        if left <= 0:
            tried.append({"dof": n, "synthesis_feasible": False, "as_built_feasible": False,
                          "reason": f"time limit of {spec.time_limit_s} s reached"})
            return False
        one = spec.model_copy(update={"dof_candidates": [n], "time_limit_s": left})
        r = synthesis.synthesize(one, progress=scaled(labelled, 0.0, 0.8)).to_dict()
        ok = r["status"] == "succeeded"
        c = composition.compose_modules(one, r, progress=scaled(labelled, 0.8, 1.0)) if ok else None
        built = bool(c is not None and c.as_built.feasible)
        tried.append({"dof": n, "synthesis_feasible": ok, "as_built_feasible": built,
                      "reason": r["reason"] if not ok else "; ".join(c.as_built.evaluation["violations"])})
        result["search"] += r["search"]
        result["seconds"] += r["seconds"]
        if built:
            found[n] = (r, c)
        return built

    best = synthesis.binary_search_order(larger, buildable)
    if best is not None:
        r, c = found[best]
        r["search"], r["seconds"] = result["search"], result["seconds"]
        r["reason"] = (f"the {first}-DoF design cannot be built from the catalog (its as-built arm misses "
                       f"the task); the smallest buildable DoF is {best}")
        r["buildable_search"] = tried
        return r, c
    result["status"] = "infeasible"
    result["reason"] = (f"the {first}-DoF design meets the task, but no as-built (catalog) arm with DoF in "
                        f"{[n for n in spec.dof_candidates if n >= first]} does; at dof {first}: {tried[0]['reason']}")
    result["buildable_search"] = tried
    return result, comp
