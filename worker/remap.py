"""Re-map a DH design to another module catalog (the ``mapping`` job kind).

The stored design's continuous DH table and joint values (its synthesis) are mapped to
the modules of the spec's catalog (:func:`service.job_requests.mapping_spec`) by the
pipeline's own stages: the as-built arm is snapped to that catalog and re-checked on the
design's own task, the H/L sequences are ranked by static torque and one is selected
(:func:`worker.composition.compose_modules`); the URDF, SRDF and BOM are exported and the
motion between the TSLs is planned (the pipeline's urdf and planning stages).  The
outcome is a new design revision (``revision_of`` the first).

``checks`` lists, in order, what the catalog's arm must pass, each ``{check, ok,
detail}``: ``as_built`` (every TSL within tolerance, clearances >= delta, after snapping
and re-optimizing the lengths on the catalog's grid), ``torques`` (an H/L sequence
within the nominal torques at every TSL) and ``planning`` (every segment planned).  The
revision is "succeeded" only when all pass; otherwise "infeasible", and ``reason`` says
that the catalog does not meet the task and which check fails.  When the as-built arm
misses the task, its URDF, SRDF and BOM are still written (for inspection) and the
motion is not planned.
"""
from __future__ import annotations

from typing import Callable, Optional

from service.spec import TaskSpec
from worker import composition, pipeline

STAGES = ("modules", "urdf", "planning")
#: the fields of the design's synthesis that the revision keeps
SYNTHESIS_FIELDS = ("dof", "dh", "joint_values", "objective", "tsl_errors", "min_obstacle_clearance",
                    "min_self_clearance", "search", "seconds")


def _stage(progress: Optional[Callable[[str, float, str], None]], stage: str) -> Callable[[float, str], None]:
    return (lambda frac, msg: progress(stage, frac, msg)) if progress else (lambda frac, msg: None)


def remap(spec: TaskSpec, design_result: dict, revision_of: Optional[str] = None,
          progress: Optional[Callable[[str, float, str], None]] = None) -> pipeline.DesignOutput:
    """Map ``design_result``'s DH design to ``spec.catalog``'s modules and re-check it.

    spec : the revision's spec (the design's with the new catalog); design_result : the
    design's ``result.json`` (its synthesis must have found a DH table).
    progress(stage, fraction, message) with stages :data:`STAGES`.
    """
    if not design_result.get("dh") or not design_result.get("joint_values"):
        raise ValueError("result: the design has no DH table to re-map (its synthesis did not succeed)")
    synthesis = {k: design_result[k] for k in SYNTHESIS_FIELDS if k in design_result}
    comp = composition.compose_modules(spec, {**synthesis, "status": "succeeded"},
                                       progress=_stage(progress, "modules"))
    result = {"status": "succeeded", "reason": "", **synthesis}
    out = pipeline.DesignOutput(result=result)
    ab = comp.as_built
    checks = [{"check": "as_built", "ok": ab.feasible,
               "detail": "every TSL within tolerance and every clearance >= the safety margin" if ab.feasible
               else "; ".join(ab.evaluation["violations"])},
              {"check": "torques", "ok": comp.selected is not None, "detail": comp.reason}]
    if ab.feasible:
        pipeline._export_and_plan(spec, result, comp, out, _stage(progress, "urdf"), _stage(progress, "planning"))
        if spec.selection == "energy":
            pipeline._select_by_energy(spec, result, comp, out, _stage(progress, "planning"))
        failed = [f"segment {s['from']} -> {s['to']}: {s['reason']}" for s in result["planning"]["segments"]
                  if not s["ok"]]
        checks.append({"check": "planning", "ok": not failed,
                       "detail": "; ".join(failed) or f"all {len(result['planning']['segments'])} segments planned"})
    else:
        result.update(comp.result_fields())
        out.artifacts.update(composition.export_artifacts(spec, comp, progress=_stage(progress, "urdf")))
        checks.append({"check": "planning", "ok": False, "detail": "not run: the as-built arm misses the task"})
    name = comp.catalog.name or "the custom catalog"
    failing = [c for c in checks if not c["ok"]]
    if failing:
        first = failing[0]
        result["status"] = "infeasible"
        result["reason"] = (f"{name} does not meet the task: the {first['check']} check fails: {first['detail']}")
    else:
        result["reason"] = (f"{name} realizes the design as {'-'.join(result['modules']['units'])} and meets the "
                            f"task (as-built arm, torques and planning checked)")
    result["checks"] = checks
    result["revision"] = {"of": revision_of, "kind": "mapping", "catalog": comp.catalog.name}
    return out
