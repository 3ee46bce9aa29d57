"""The HTTP edge: FastAPI routes over :class:`service.store.Store`.

Routes parse, call one store function and return a response model.  Every error is a
:class:`~service.errors.ServiceError` rendered by one handler as ``ErrorBody``, and each
route declares its errors in ``responses=`` so they are part of the OpenAPI contract.
"""
from __future__ import annotations

import json
import logging
from contextlib import asynccontextmanager
from typing import Annotated, Any, AsyncIterator, Optional
from urllib.parse import urlencode

from fastapi import APIRouter, Depends, FastAPI, Header, Query, Request, Response
from fastapi.responses import StreamingResponse
from fastapi.concurrency import run_in_threadpool

from modsynth.engine.modules.catalog import default_catalog_dict
from modsynth.engine.spec import TaskSpec
from modsynth.service import __version__, events, imports
from modsynth.service.artifacts import artifacts, download_doc
from modsynth.service.auth import TooManyRequests, Unauthorized, authenticate, caller, parse_keys, RateLimit
from modsynth.service.deps import SettingsDep, StoreDep, design_or_404, owned_path_objects
from modsynth.service.errors import (ArtifactNotReady, BodyTooLarge, Conflict, FieldError, InvalidRequest, NotFound,
                            RequestTimeout, Unavailable, install_handlers, responses)
from modsynth.service.exports import exports
from modsynth.service.guards import BodyLimit
from modsynth.service.jobs import Job, JobStatus
from modsynth.service.job_requests import MappingRequest, PlanRequest
from modsynth.service.schemas import (Accepted, DesignPage, DesignView, Health, JobView, PlanAccepted,
                             PlanView, Readiness, design_item, design_view, job_view, links, plan_links, plan_view)
from modsynth.service.settings import Settings
from modsynth.service.records import QuotaReached, StoredSpec
from modsynth.service.store import Store
from modsynth.service.validation import Validator, check_mapping, check_plan, check_spec, document_bodies, json_body
from modsynth.service.views import PagesRenderer, assets, docs as offline_docs, views

log = logging.getLogger("modsynth.api")


def no_unknown_query(request: Request) -> None:
    """422 for a query parameter the route does not declare (a typo must not be ignored)."""
    known: set[str] = set()
    stack = [getattr(request.scope.get("route"), "dependant", None)]
    while stack:  # the route's own parameters and those of its dependencies
        dep = stack.pop()
        if dep is not None:
            known.update(p.alias for p in dep.query_params)
            stack.extend(dep.dependencies)
    unknown = sorted(set(request.query_params) - known)
    if unknown:
        allowed = ", ".join(sorted(known)) or "none"
        raise InvalidRequest(f"unknown query parameter(s): {', '.join(unknown)} (allowed: {allowed})",
                             [FieldError(field=k, message="unknown query parameter") for k in unknown])


designs = APIRouter(tags=["designs"])
jobs = APIRouter(tags=["jobs"])
revisions = APIRouter(tags=["plans and mappings"])
ops = APIRouter()


def create_app(settings: Optional[Settings] = None, pages: Optional[PagesRenderer] = None,
               exporter: Optional[Any] = None, importer: Optional[Any] = None) -> FastAPI:
    """The FastAPI app.  The store is opened on startup (never at import time).  pages :
    what draws the viewer and plots, exporter : what builds the MoveIt package and the
    trajectories (:class:`service.exports.Exporter`), importer : what converts CoBRA
    tasks and uploaded mesh files (``modsynth serve`` passes the engine's); without
    them those routes answer 404 saying so."""
    settings = settings or Settings()

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        app.state.store = Store.open(settings.url())
        app.state.validator = Validator()
        app.state.feed = events.JobFeed(app.state.store)
        if not app.state.api_keys:
            log.warning("authentication is off (MODSYNTH_API_KEYS is unset): every client sees every design")
        yield
        app.state.validator.close()
        app.state.store.close()

    app = FastAPI(title="modsynth", version=__version__, lifespan=lifespan, docs_url=None, redoc_url=None,
                  dependencies=[Depends(no_unknown_query)],
                  description="Design a custom modular robot arm for a set of task-space "
                              "locations among obstacles: submit a task spec, poll the job, "
                              "download the URDF, BOM and paths.")
    app.state.settings = settings
    app.state.pages = pages
    app.state.exporter = exporter
    app.state.importer = importer
    admins = parse_keys(settings.admin_keys)
    app.state.api_keys = {**parse_keys(settings.api_keys), **admins}
    app.state.admin_names = set(admins.values())
    app.state.rate_limit = RateLimit(settings.rate_per_min) if settings.rate_per_min else None
    app.add_middleware(BodyLimit, limit=settings.max_body_bytes, timeout_s=settings.body_timeout_s)
    install_handlers(app)
    app.add_exception_handler(QuotaReached, lambda _r, e: TooManyRequests(str(e), 3600).response())
    # every guarded route: the caller's key, then the one ownership check of the objects its path names
    guarded = {"dependencies": [Depends(authenticate), Depends(owned_path_objects)],
               "responses": responses(Unauthorized, TooManyRequests)}
    for router in (designs, artifacts, exports, views, jobs, revisions):
        app.include_router(router, **guarded)
    for router in (ops, offline_docs, assets):  # no key: liveness, the docs, the viewer's scripts
        app.include_router(router)
    document_bodies(app, PlanRequest, MappingRequest)
    return app



def _job_or_404(store: Store, job_id: str) -> Job:
    j = store.get_job(job_id)  # its owner was checked by owned_path_objects
    if j is None:
        raise NotFound(f"no job with id {job_id!r}")
    return j


# ---- designs ------------------------------------------------------------------------


def _spec_examples() -> dict[str, dict[str, Any]]:
    """Request examples of ``POST /designs`` (the README's and examples/ are longer)."""
    return {
        "one_tsl": {"summary": "one position-only TSL, no obstacles (a 2-DoF arm in seconds)",
                    "value": {"name": "one-point", "task_locations": [{"position": [0.3, 0.0, 0.3]}],
                              "dof_candidates": [2, 3]}},
        "tsls_among_boxes": {
            "summary": "two TSLs, one a full pose with its own tolerances, beside a box",
            "value": {"name": "pick-and-place", "description": "pick at the left, place on the right",
                      "task_locations": [
                          {"position": [0.3, 0.2, 0.3]},
                          {"position": [0.3, -0.2, 0.3], "orientation_rpy": [0.0, 1.5708, 0.0],
                           "position_tolerance": 0.005, "orientation_tolerance": 0.05}],
                      "obstacles": [{"type": "box", "name": "table", "size": [0.6, 0.8, 0.05],
                                     "position": [0.4, 0.0, 0.0], "rpy": [0.0, 0.0, 0.0]}],
                      "payload_kg": 0.2, "seed": 0}},
    }


@designs.post("/designs", operation_id="submitDesign",
              summary="Submit a task spec for design", status_code=202, response_model=Accepted,
              responses={200: {"model": Accepted, "description": "replay of an Idempotency-Key"},
                         **responses(Conflict, BodyTooLarge, RequestTimeout, InvalidRequest)},
              openapi_extra={"requestBody": {"required": True, "content": {"application/json": {
                  "schema": {"$ref": "#/components/schemas/TaskSpec"}, "examples": _spec_examples()}}}})
async def submit_design(request: Request, store: StoreDep, settings: SettingsDep, response: Response,
                        idempotency_key: Annotated[Optional[str], Header(max_length=200)] = None) -> Accepted:
    """Queue a design job for a task spec (202, ``Location``: the design), or replay an
    Idempotency-Key (200).  The body is parsed and validated off the event loop."""
    checked = await run_in_threadpool(request.app.state.validator.run, check_spec, await request.body())
    return await run_in_threadpool(_submit, checked, store, settings, response, idempotency_key)


def _submit(spec: StoredSpec, store: Store, settings: Settings, response: Response,
            idempotency_key: Optional[str]) -> Accepted:
    d, created = store.create_design(spec, settings.max_attempts, idempotency_key, owner=caller().name,
                                     key_ttl_s=settings.idempotency_ttl_s or None, quota=settings.quota_designs)
    if not created:
        if d.spec_hash != spec.hash:
            raise Conflict(f"Idempotency-Key {idempotency_key!r} was used for a different spec")
        response.status_code = 200
    response.headers["Location"] = f"/designs/{d.id}"
    return Accepted(id=d.id, job_id=d.job.id, status=d.job.status, links=links(d.id, d.job.id))


@designs.post("/designs/cobra", operation_id="submitCobraTask",
              summary="Submit a CoBRA task for design", status_code=202, response_model=Accepted, openapi_extra=imports.COBRA_BODY,
              responses={200: {"model": Accepted, "description": "replay of an Idempotency-Key"},
                         **responses(Conflict, BodyTooLarge, RequestTimeout, InvalidRequest, ArtifactNotReady)})
async def submit_cobra(request: Request, store: StoreDep, settings: SettingsDep, response: Response,
                       idempotency_key: Annotated[Optional[str], Header(max_length=200)] = None) -> Accepted:
    """Queue a design job for a CoBRA task (converted as `modsynth import-cobra` does; the
    mesh files it names as multipart file parts).  Unsupported elements are a 422 naming them."""
    checked = await imports.import_body(request, imports.cobra_body)
    return await run_in_threadpool(_submit, checked, store, settings, response, idempotency_key)


@designs.post("/designs/files", operation_id="submitDesignWithMeshFiles",
              summary="Submit a task spec with uploaded mesh files", status_code=202, response_model=Accepted, openapi_extra=imports.FILES_BODY,
              responses={200: {"model": Accepted, "description": "replay of an Idempotency-Key"},
                         **responses(Conflict, BodyTooLarge, RequestTimeout, InvalidRequest, ArtifactNotReady)})
async def submit_with_files(request: Request, store: StoreDep, settings: SettingsDep, response: Response,
                            idempotency_key: Annotated[Optional[str], Header(max_length=200)] = None) -> Accepted:
    """Queue a design job for a task spec whose mesh obstacles are uploaded files (STL, OBJ,
    PLY; multipart part ``spec`` plus one file part per mesh, matched by file name)."""
    checked = await imports.import_body(request, imports.files_body)
    return await run_in_threadpool(_submit, checked, store, settings, response, idempotency_key)


@designs.get("/designs", operation_id="listDesigns",
             summary="List designs, newest first", response_model=DesignPage, responses=responses(InvalidRequest))
def list_designs(store: StoreDep, limit: Annotated[int, Query(ge=1, le=100)] = 20,
                 offset: Annotated[int, Query(ge=0, le=2**31)] = 0,
                 status: Annotated[Optional[JobStatus], Query(description="only designs whose job has this status")] = None,
                 name: Annotated[Optional[str], Query(max_length=200, description="only designs whose name contains "
                                                                                  "this (case-insensitive)")] = None
                 ) -> DesignPage:
    """Designs, newest first; ``total`` counts those that match the filters."""
    page, total = store.list_designs(limit, offset, status=status.value if status else None, name=name,
                                     owner=caller().scope)
    items = [design_item(d) for d in page]
    query = {"limit": limit, "offset": offset + limit, "status": status and status.value, "name": name}
    nxt = "/designs?" + urlencode({k: v for k, v in query.items() if v is not None}) if offset + limit < total else None
    return DesignPage(items=items, total=total, limit=limit, offset=offset, next=nxt)


@designs.get("/designs/{design_id}", operation_id="getDesign",
             summary="Get a design and its result", response_model=DesignView, response_model_exclude_unset=True,
             responses=responses(NotFound, InvalidRequest))
def get_design(design_id: str, store: StoreDep) -> DesignView:
    """The spec summary, the job, and the result once done."""
    d = design_or_404(store, design_id)
    return design_view(d if d.summary is not None else design_or_404(store, design_id, with_spec=True))


@designs.get("/designs/{design_id}/spec", operation_id="getDesignSpec",
             summary="Get a design's validated task spec", response_class=Response,
             responses={200: {"model": TaskSpec, "description": "the spec as submitted (defaults filled in)"},
                        **responses(NotFound, InvalidRequest)})
def get_spec(design_id: str, store: StoreDep) -> Response:
    """The task spec as submitted and validated (every default filled in): re-POST it to
    run the same design again."""
    spec = design_or_404(store, design_id, with_spec=True).spec
    return Response(json.dumps(spec, indent=2), media_type="application/json")


@designs.delete("/designs/{design_id}", operation_id="deleteDesign",
                summary="Delete an ended design", status_code=204, response_class=Response,
                responses=responses(NotFound, Conflict, InvalidRequest))
def delete_design(design_id: str, store: StoreDep) -> Response:
    """Delete a design whose jobs ended, with its files, plans and job history (204)."""
    design_or_404(store, design_id)
    live = store.delete_design(design_id)
    if live is not None:
        raise Conflict(f"design {design_id} has a {live.value} job; cancel it first")
    return Response(status_code=204)


# ---- jobs ---------------------------------------------------------------------------


@jobs.get("/jobs/{job_id}", operation_id="getJob", summary="Get a job's status and progress", response_model=JobView,
          responses={304: {"description": "not modified: the job is as the `If-None-Match` ETag says"},
                     **responses(NotFound, InvalidRequest)})
def get_job(job_id: str, store: StoreDep, if_none_match: Annotated[Optional[str], Header(
        max_length=1000, description="an ETag of this job from an earlier answer: 304 while it is unchanged")] = None
            ) -> Response:
    """Kind, status, stage and progress of a job (design, planning or mapping), with an
    ``ETag``: a poll that sends it as ``If-None-Match`` gets 304 and no body until the job
    changes.  ``GET /jobs/{id}/events`` streams the changes instead."""
    job = _job_or_404(store, job_id)
    plan = store.get_plan(job.id, by_job=True) if job.kind == "planning" else None
    body = job_view(job, plan.id if plan else None).model_dump_json().encode()
    tag = events.etag(body)
    if events.matches(if_none_match, tag):
        return Response(status_code=304, headers={"ETag": tag})
    return Response(body, media_type="application/json", headers={"ETag": tag, "Cache-Control": "no-cache"})


@jobs.get("/jobs/{job_id}/events", operation_id="followJobEvents", summary="Follow a job's progress as Server-Sent Events",
          response_class=Response, responses={200: {
    "content": {"text/event-stream": {"schema": {"type": "string"}, "example": (
        'event: job\ndata: {"id": "...", "status": "running", "stage": "search", "progress": 0.42, '
        '"message": "dof 3: start 5/64", "eta_s": 12.5}\n\nevent: end\ndata: {"id": "...", '
        '"status": "succeeded"}\n\n')}},
    "description": "Server-Sent Events: `event: job` with `data` {id, status, stage, progress, message, eta_s} "
                   "at once and on every change, a `: keep-alive` comment every 15 s, then `event: end` "
                   "({id, status}) once the job has ended, and the stream closes"},
    **responses(NotFound, InvalidRequest)})
async def job_events(job_id: str, request: Request, store: StoreDep) -> Response:
    """The job's progress as it happens (Server-Sent Events), ending when the job ends: the
    same status, stage, progress, message and eta_s as ``GET /jobs/{id}``, without polling."""
    job = await run_in_threadpool(_job_or_404, store, job_id)
    return StreamingResponse(request.app.state.feed.follow(job), media_type="text/event-stream",
                             headers={"Cache-Control": "no-cache", "X-Accel-Buffering": "no"})


@jobs.post("/jobs/{job_id}/cancel", operation_id="cancelJob",
           summary="Cancel a job", response_model=JobView,
           responses=responses(NotFound, Conflict, InvalidRequest))
def cancel_job(job_id: str, store: StoreDep) -> JobView:
    """Cancel a queued job now, or ask a running job's worker to stop (within seconds)."""
    before = _job_or_404(store, job_id)
    job = store.request_cancel(job_id)
    if job is None:
        raise NotFound(f"no job with id {job_id!r}")
    if before.status is JobStatus.queued and job.status is JobStatus.cancelled:  # it never ran: no worker logs it
        log.info("job %s ended: cancelled while queued after %.1f s", job.id, job.finished_at - job.created_at)
    if job.status.terminal and job.status is not JobStatus.cancelled:
        raise Conflict(f"job {job_id} already ended {job.status.value}")
    return job_view(job)


# ---- catalog and liveness -----------------------------------------------------------


@ops.get("/modules", operation_id="getModuleCatalog",
         summary="Get the default module catalog", response_model=dict[str, Any], tags=["catalog"])
def get_modules() -> dict[str, Any]:
    """The default module catalog (a spec's ``catalog`` is deep-merged over it)."""
    return default_catalog_dict()


@ops.head("/healthz", include_in_schema=False)
@ops.get("/healthz", operation_id="getHealth",
         summary="Liveness check", response_model=Health, tags=["ops"])
def healthz() -> Health:
    """Liveness: answers while the API process serves (touches no database)."""
    return Health(status="ok")


@ops.head("/readyz", include_in_schema=False)
@ops.get("/readyz", operation_id="getReadiness",
         summary="Readiness check", response_model=Readiness, tags=["ops"], responses=responses(Unavailable))
def readyz(store: StoreDep, settings: SettingsDep) -> Readiness:
    """Readiness: the database can be read and written and is the file opened at start, a
    worker heartbeat is fresh (within ``lease_s``), and the disk has headroom; else 503
    naming each failed check in ``fields``."""
    checks = store.readiness(settings.lease_s, settings.min_free_mb * 2**20)
    if not settings.readyz_workers:
        checks["workers"] = None
    failed = [FieldError(field=k, message=v) for k, v in checks.items() if v]
    if failed:
        raise Unavailable("not ready: " + "; ".join(f"{f.field}: {f.message}" for f in failed), failed)
    return Readiness(status="ready", checks={k: "ok" for k in checks})


# ---- plans and mappings: jobs on a stored design -------------------------------------


@revisions.post("/designs/{design_id}/plans", operation_id="submitPlan",
                summary="Re-plan a design's arm through new targets", status_code=202, response_model=PlanAccepted,
                responses=responses(NotFound, Conflict, BodyTooLarge, InvalidRequest), openapi_extra=json_body(PlanRequest))
async def submit_plan(design_id: str, request: Request, store: StoreDep, settings: SettingsDep) -> PlanAccepted:
    """Queue a ``planning`` job: the design's as-built arm, unchanged, through new task locations
    (among the design's obstacles, or the request's): collision-aware IK per TSL, branches that
    connect, every segment planned, timed and re-checked densely."""
    d = await run_in_threadpool(design_or_404, store, design_id, True)
    if not (d.result or {}).get("as_built"):
        raise Conflict(f"design {design_id} is {d.job.status.value} and has no as-built arm to plan for")
    text = await run_in_threadpool(request.app.state.validator.run, check_plan, await request.body(), d.spec)
    p = await run_in_threadpool(store.create_plan, design_id, text, settings.max_attempts, caller().name,
                                settings.quota_designs)
    return PlanAccepted(id=p.id, job_id=p.job.id, design_id=design_id, status=p.job.status,
                        links=plan_links(p.id, p.job.id, design_id))


@revisions.get("/plans/{plan_id}", operation_id="getPlan",
               summary="Get a plan and its result", response_model=PlanView, responses=responses(NotFound, InvalidRequest))
def get_plan(plan_id: str, store: StoreDep) -> PlanView:
    """The plan: its job, and once done which TSLs were reached and which segments planned."""
    p = store.get_plan(plan_id)
    if p is None:
        raise NotFound(f"no plan with id {plan_id!r}")
    return plan_view(p)


@revisions.get("/plans/{plan_id}/paths", operation_id="getPlanPaths",
               summary="Download a plan's paths.json", response_class=Response, responses=download_doc("application/json"))
def get_plan_paths(plan_id: str, store: StoreDep) -> Response:
    """The plan's timed joint-space paths (``paths.json``, shaped like a design's)."""
    p = store.get_plan(plan_id)
    if p is None:
        raise ArtifactNotReady(f"no plan with id {plan_id!r}")
    content = store.get_plan_paths(plan_id)
    if content is None:
        raise ArtifactNotReady(f"plan {plan_id} is {p.job.status.value}; paths.json is stored when its job ends"
                               if not p.job.status.terminal else f"plan {plan_id} ended {p.job.status.value} "
                               "without paths.json")
    return Response(content, media_type="application/json",
                    headers={"Content-Disposition": f'attachment; filename="{plan_id}-paths.json"'})


@revisions.post("/designs/{design_id}/mappings", operation_id="submitMapping",
                summary="Re-map a design to another catalog", status_code=202, response_model=Accepted,
                responses=responses(NotFound, Conflict, BodyTooLarge, InvalidRequest),
                openapi_extra=json_body(MappingRequest))
async def submit_mapping(design_id: str, request: Request, store: StoreDep, settings: SettingsDep) -> Accepted:
    """Queue a ``mapping`` job: the design's DH table mapped to another catalog's modules, the
    as-built arm re-checked on the design's task, H/L selected, URDF/SRDF/BOM exported, as a
    new design (``revision_of`` this one); its result's ``checks`` say which check fails."""
    d = await run_in_threadpool(design_or_404, store, design_id, True)
    if not (d.result or {}).get("dh"):
        raise Conflict(f"design {design_id} is {d.job.status.value} and has no DH design to re-map")
    spec = await run_in_threadpool(request.app.state.validator.run, check_mapping, await request.body(), d.spec,
                                   d.result["dof"])
    rev, _ = await run_in_threadpool(lambda: store.create_design(
        spec, settings.max_attempts, revision_of=design_id, owner=caller().name, quota=settings.quota_designs))
    return Accepted(id=rev.id, job_id=rev.job.id, status=rev.job.status, links=links(rev.id, rev.job.id),
                    revision_of=design_id)
