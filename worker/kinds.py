"""The three job kinds of the queue: what a worker runs for a claimed job.

- ``design``: the pipeline (:func:`engine.pipeline.run_design`) on the design's spec;
- ``mapping``: :func:`engine.remap.remap` of the parent design (``revision_of``) to the
  revision's catalog; the result and files are the revision's;
- ``planning``: :func:`engine.replan.replan` of the design's arm for the plan's targets;
  the result and ``paths.json`` are the plan's.

Every kind reports (stage, fraction, message) through the same callback and checks the
same cancel flag at every report, so leases, retries, cancel and progress work alike.
Queue side (reads the store); the engine modules it calls are pure.
"""
from __future__ import annotations

from typing import Callable, Optional

from modsynth.service.jobs import Job
from modsynth.service.job_requests import PlanRequest, plan_spec
from modsynth.engine.spec import TaskSpec
from modsynth.service.store import Store
from modsynth.engine.pipeline import STAGE_SHARES as DESIGN_SHARES
from modsynth.engine.pipeline import STAGES as DESIGN_STAGES
from modsynth.engine.pipeline import Cancelled, DesignOutput, run_design

STAGES = {"design": DESIGN_STAGES, "mapping": ("modules", "urdf", "planning"), "planning": ("ik", "planning")}
#: each stage's share of a job's overall progress (equal where none is given)
SHARES = {"design": DESIGN_SHARES}


def overall(kind: str, stage: str, frac: float) -> float:
    """A job's overall progress in [0, 1] at ``frac`` of ``stage`` (an unknown stage: the first)."""
    stages = STAGES[kind]
    shares = SHARES.get(kind, (1.0 / len(stages),) * len(stages))
    i = stages.index(stage) if stage in stages else 0
    return min(max(sum(shares[:i]) + shares[i] * min(max(frac, 0.0), 1.0), 0.0), 1.0)


def _checked(progress: Callable[[str, float, str], None], should_cancel: Callable[[], bool]):
    def report(stage: str, frac: float, msg: str) -> None:
        if should_cancel():
            raise Cancelled(f"cancelled during {stage}")
        progress(stage, frac, msg)
    return report


def _stored_design(store: Store, design_id: Optional[str], what: str):
    design = store.get_design(design_id) if design_id else None
    if design is None or design.result is None:
        raise ValueError(f"{what} {design_id}: no stored result")
    return design


def run_kind(store: Store, job: Job, progress: Callable[[str, float, str], None],
             should_cancel: Callable[[], bool]) -> DesignOutput:
    """Run ``job`` by its kind; the output is stored by :meth:`Store.finish`."""
    from threadpoolctl import threadpool_limits

    design = store.get_design(job.design_id)
    if job.kind == "design":
        return run_design(TaskSpec.model_validate(design.spec if design else None), progress=progress,
                          should_cancel=should_cancel)
    report = _checked(progress, should_cancel)
    with threadpool_limits(limits=1):  # as the pipeline: the stages' matrices are small
        if job.kind == "mapping":
            from modsynth.engine.remap import remap

            parent = _stored_design(store, design.revision_of if design else None, "design")
            return remap(TaskSpec.model_validate(design.spec), parent.result, parent.id, progress=report)
        if job.kind == "planning":
            from modsynth.engine.replan import replan

            plan = store.get_plan(job.id, by_job=True)
            if plan is None:
                raise ValueError(f"job {job.id}: no plan")
            design = _stored_design(store, plan.design_id, "design")
            spec = plan_spec(design.spec, PlanRequest.model_validate(plan.request))
            doc, paths = replan(spec, design.result, progress=report)
            doc["design_id"] = design.id
            return DesignOutput(result=doc, artifacts={"paths.json": paths})
    raise ValueError(f"job {job.id}: unknown kind {job.kind!r}")
