"""Response models of the HTTP API and their construction from store objects."""
from __future__ import annotations

from datetime import datetime, timezone
from typing import Any, Literal, Optional

from pydantic import BaseModel, Field

from service.jobs import Job, JobStatus
from service.store import Design, DesignSummary

PLOT_NAMES = ("joints", "torques", "clearance", "search")  # the plots of worker.plots (tests/test_viewer.py)


class Links(BaseModel):
    design: str
    job: str
    cancel: str
    urdf: str
    srdf: str
    bom: str
    paths: str
    viewer: str = Field(description="the 3D viewer page (HTML)")
    plots: dict[str, str] = Field(description="PNG plots by name: joints, torques, clearance, search")


class Accepted(BaseModel):
    id: str = Field(description="the design id")
    job_id: str
    status: JobStatus
    links: Links


class JobView(BaseModel):
    id: str
    design_id: str
    status: JobStatus
    stage: Optional[str] = Field(description="synthesis, modules, urdf or planning")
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


class Health(BaseModel):
    status: Literal["ok"]


def timestamp(t: Optional[float]) -> Optional[datetime]:
    return None if t is None else datetime.fromtimestamp(t, timezone.utc)


def links(design_id: str, job_id: str) -> Links:
    base = f"/designs/{design_id}"
    return Links(design=base, job=f"/jobs/{job_id}", cancel=f"/jobs/{job_id}/cancel",
                 urdf=f"{base}/urdf", srdf=f"{base}/srdf", bom=f"{base}/bom?format=json", paths=f"{base}/paths",
                 viewer=f"{base}/viewer", plots={n: f"{base}/plots/{n}.png" for n in PLOT_NAMES})


def job_view(j: Job) -> JobView:
    return JobView(id=j.id, design_id=j.design_id, status=j.status, stage=j.stage,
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
                      artifacts=list(d.artifacts), links=links(d.id, d.job.id))
