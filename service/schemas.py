"""Response models of the HTTP API and their construction from store objects."""
from __future__ import annotations

from datetime import datetime, timezone
from typing import Any, Literal, Optional

from pydantic import BaseModel, Field

from service.jobs import Job, JobStatus
from service.store import Design, DesignSummary, Plan


class Links(BaseModel):
    design: str
    job: str
    cancel: str
    urdf: str
    srdf: str
    bom: str
    paths: str


class Accepted(BaseModel):
    id: str = Field(description="the design id")
    job_id: str
    status: JobStatus
    links: Links
    revision_of: Optional[str] = Field(default=None, description="a mapping's revision: the design it re-maps")


class JobView(BaseModel):
    id: str
    design_id: str
    kind: Literal["design", "planning", "mapping"] = Field(
        description="design: the pipeline on a spec; mapping: re-map a design to another catalog (design_id is "
                    "the new revision); planning: re-plan a design's arm for new targets (see plan_id)")
    plan_id: Optional[str] = Field(default=None, description="the plan a planning job computes")
    status: JobStatus
    stage: Optional[str] = Field(description="design: synthesis, modules, urdf or planning; mapping: modules, "
                                             "urdf or planning; planning: ik or planning")
    progress: float = Field(ge=0, le=1)
    attempts: int
    max_attempts: int
    error: Optional[str]
    cancel_requested: bool
    created_at: datetime
    started_at: Optional[datetime]
    finished_at: Optional[datetime]


class SpecSummary(BaseModel):
    name: Optional[str]
    n_task_locations: int
    n_obstacles: int
    dof_candidates: list[int]
    payload_kg: float
    seed: int


class DesignView(BaseModel):
    id: str
    name: Optional[str]
    created_at: datetime
    status: JobStatus
    job: JobView
    spec: SpecSummary
    result: Optional[dict[str, Any]] = Field(description="the result.json document once the job is done")
    artifacts: list[str]
    links: Links
    revision_of: Optional[str] = Field(default=None, description="the design this revision re-maps (a mapping)")


class DesignItem(BaseModel):
    id: str
    name: Optional[str]
    created_at: datetime
    status: JobStatus
    links: Links


class DesignPage(BaseModel):
    items: list[DesignItem]
    total: int
    limit: int
    offset: int
    next: Optional[str] = Field(description="the next page, or null on the last page")


class PlanLinks(BaseModel):
    plan: str
    job: str
    cancel: str
    paths: str
    design: str


class PlanAccepted(BaseModel):
    id: str = Field(description="the plan id")
    job_id: str
    design_id: str
    status: JobStatus
    links: PlanLinks


class PlanView(BaseModel):
    id: str
    design_id: str
    created_at: datetime
    status: JobStatus
    job: JobView
    n_task_locations: int
    obstacles: Literal["design", "request"] = Field(description="whose obstacles are planned among")
    result: Optional[dict[str, Any]] = Field(
        description="once done: status, reason, targets (per TSL: reachable, reason, joint_values), "
                    "unreachable (indices), planning (segments with reasons and dense checks)")
    links: PlanLinks


class Health(BaseModel):
    status: Literal["ok"]


def timestamp(t: Optional[float]) -> Optional[datetime]:
    return None if t is None else datetime.fromtimestamp(t, timezone.utc)


def links(design_id: str, job_id: str) -> Links:
    base = f"/designs/{design_id}"
    return Links(design=base, job=f"/jobs/{job_id}", cancel=f"/jobs/{job_id}/cancel",
                 urdf=f"{base}/urdf", srdf=f"{base}/srdf", bom=f"{base}/bom?format=json", paths=f"{base}/paths")


def plan_links(plan_id: str, job_id: str, design_id: str) -> PlanLinks:
    return PlanLinks(plan=f"/plans/{plan_id}", job=f"/jobs/{job_id}", cancel=f"/jobs/{job_id}/cancel",
                     paths=f"/plans/{plan_id}/paths", design=f"/designs/{design_id}")


def plan_view(p: Plan) -> PlanView:
    return PlanView(id=p.id, design_id=p.design_id, created_at=timestamp(p.created_at), status=p.job.status,
                    job=job_view(p.job, p.id), n_task_locations=len(p.request["task_locations"]),
                    obstacles="design" if p.request.get("obstacles") is None else "request", result=p.result,
                    links=plan_links(p.id, p.job.id, p.design_id))


def job_view(j: Job, plan_id: Optional[str] = None) -> JobView:
    return JobView(id=j.id, design_id=j.design_id, kind=j.kind, plan_id=plan_id, status=j.status, stage=j.stage,
                   progress=min(max(j.progress, 0.0), 1.0), attempts=j.attempts,
                   max_attempts=j.max_attempts, error=j.error, cancel_requested=j.cancel_requested,
                   created_at=timestamp(j.created_at), started_at=timestamp(j.started_at),
                   finished_at=timestamp(j.finished_at))


def design_item(d: DesignSummary) -> DesignItem:
    return DesignItem(id=d.id, name=d.name, created_at=timestamp(d.created_at), status=d.status,
                      links=links(d.id, d.job_id))


def design_view(d: Design) -> DesignView:
    s = d.spec
    summary = SpecSummary(name=s.get("name"), n_task_locations=len(s["task_locations"]),
                          n_obstacles=len(s.get("obstacles", [])), dof_candidates=s["dof_candidates"],
                          payload_kg=s["payload_kg"], seed=s["seed"])
    return DesignView(id=d.id, name=d.name, created_at=timestamp(d.created_at), status=d.job.status,
                      job=job_view(d.job), spec=summary, result=d.result,
                      artifacts=list(d.artifacts), links=links(d.id, d.job.id), revision_of=d.revision_of)
