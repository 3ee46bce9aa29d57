"""Re-map a DH design to another module catalog (the ``mapping`` job kind).

The stored design's continuous DH table and joint values (its synthesis) are mapped to
the modules of the spec's catalog (:func:`service.job_requests.mapping_spec`) by the
pipeline's own stages: the as-built arm is snapped to that catalog and re-checked on the
design's own task, the H/L sequences are ranked by static torque and one is selected
(:func:`engine.composition.compose_modules`); the URDF, SRDF and BOM are exported and the
motion between the TSLs is planned (the pipeline's urdf and planning stages).  The
outcome is a new design revision (``revision_of`` the first).

``checks`` are the design search's four (:mod:`engine.design_search`: reach,
clearance, torque, motion, each ``{ok, reason}``) on the catalog's as-built arm, from
one thorough as-built search.  The revision is "succeeded" only when all pass;
otherwise "infeasible", and ``reason`` says that the catalog does not meet the task and
which check fails.  When the as-built arm misses the task, its URDF, SRDF and BOM are
still written (for inspection) and the motion is not planned.
"""
from __future__ import annotations

import time
from typing import Callable, Optional

from modsynth.engine.spec import TaskSpec
from modsynth.engine import composition, margins, pipeline
from modsynth.engine.design_search import check_design
from modsynth.engine.export.names import spec_artifacts
from modsynth.engine.task import placed, prepare_task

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
    deadline = time.monotonic() + spec.time_limit_s
    task = placed(prepare_task(spec), design_result.get("base_pose"))  # the base chosen in base_region
    stage = _stage(progress, "modules")
    cand = check_design(task, {**synthesis, "status": "succeeded"}, deadline, stage, thorough=True)
    margins.judge(task, cand)  # strict margins fail its checks; preferred ones are reported below
    result = {**cand.result, "status": "succeeded", "reason": ""}
    if design_result.get("base_pose") is not None:
        result["base_pose"] = design_result["base_pose"]
    out = pipeline.DesignOutput(result=result, artifacts=cand.artifacts or
                                composition.export_artifacts(task, cand.comp, progress=_stage(progress, "urdf")))
    if cand.ok and spec.selection == "energy":
        pipeline.select_by_energy(task, result, cand.comp, out, _stage(progress, "planning"), deadline)
    name = cand.comp.catalog.name or "the custom catalog"
    failed = cand.failed_check()
    if failed:
        result["status"] = "infeasible"
        result["reason"] = (f"{name} does not meet the task: the {failed} check fails: "
                            f"{result['checks'][failed]['reason']}")
    else:
        result["reason"] = (f"{name} realizes the design as {'-'.join(result['modules']['units'])} and does "
                            f"the job (reach, clearance, torque and motion checked)")
    result["revision"] = {"of": revision_of, "kind": "mapping", "catalog": cand.comp.catalog.name}
    _stage(progress, "planning")(1.0, result["status"])
    result["margins"] = margins.report(task, result)
    out.artifacts = spec_artifacts(spec, out.artifacts)
    return out
