"""The HTTP edge: FastAPI routes over :class:`service.store.Store`.

Routes parse, call one store function and return a response model.  Every error is a
:class:`~service.errors.ServiceError` rendered by one handler as ``ErrorBody``, and each
route declares its errors in ``responses=`` so they are part of the OpenAPI contract.
"""
from __future__ import annotations

from contextlib import asynccontextmanager
from typing import Annotated, Any, AsyncIterator, Literal, Optional

from fastapi import APIRouter, Depends, FastAPI, Header, Query, Request, Response
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from service.catalog import default_catalog_dict
from service.errors import (ArtifactNotReady, BodyTooLarge, Conflict, InvalidRequest, NotFound,
                            install_handlers, responses)
from service.jobs import Job, JobStatus
from service.schemas import (Accepted, DesignPage, DesignView, Health, JobView, design_item,
                             design_view, job_view, links)
from service.settings import Settings
from service.spec import TaskSpec
from service.store import Design, Store, spec_hash
from service.views import PagesRenderer, docs as offline_docs, views


class BodyLimit:
    """ASGI middleware: 413 for a body over ``limit`` bytes, declared or streamed."""

    def __init__(self, app: ASGIApp, limit: int):
        self.app, self.limit = app, limit

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        too_large = BodyTooLarge(f"request body is over the limit of {self.limit} bytes")
        declared = dict(scope["headers"]).get(b"content-length")
        if declared is not None and declared.isdigit() and int(declared) > self.limit:
            return await too_large.response()(scope, receive, send)
        chunks, size, more = [], 0, True
        while more:
            message = await receive()
            if message["type"] != "http.request":
                break
            chunks.append(message.get("body", b""))
            size += len(chunks[-1])
            more = message.get("more_body", False)
            if size > self.limit:
                return await too_large.response()(scope, receive, send)
        body = b"".join(chunks)
        sent = False

        async def replay() -> Message:
            nonlocal sent
            if not sent:
                sent = True
                return {"type": "http.request", "body": body, "more_body": False}
            return await receive()

        await self.app(scope, replay, send)



def get_store(request: Request) -> Store:
    return request.app.state.store


def get_settings(request: Request) -> Settings:
    return request.app.state.settings


StoreDep = Annotated[Store, Depends(get_store)]
SettingsDep = Annotated[Settings, Depends(get_settings)]

designs = APIRouter(tags=["designs"])
artifacts = APIRouter(tags=["artifacts"])
jobs = APIRouter(tags=["jobs"])
ops = APIRouter()


def create_app(settings: Optional[Settings] = None, pages: Optional[PagesRenderer] = None) -> FastAPI:
    """The FastAPI app.  The store is opened on startup (never at import time).  pages :
    what draws the viewer and plots (``modsynth serve`` passes the engine's); without it
    those routes answer 404 saying so."""
    settings = settings or Settings()

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        app.state.store = Store.open(settings.url())
        yield
        app.state.store.close()

    app = FastAPI(title="modsynth", version="0.1.0", lifespan=lifespan, docs_url=None, redoc_url=None,
                  description="Design a custom modular robot arm for a set of task-space "
                              "locations among obstacles: submit a task spec, poll the job, "
                              "download the URDF, BOM and paths.")
    app.state.settings = settings
    app.state.pages = pages
    app.add_middleware(BodyLimit, limit=settings.max_body_bytes)
    install_handlers(app)
    for router in (designs, artifacts, views, jobs, ops, offline_docs):
        app.include_router(router)
    return app


def _design_or_404(store: Store, design_id: str) -> Design:
    d = store.get_design(design_id)
    if d is None:
        raise NotFound(f"no design with id {design_id!r}")
    return d


def _job_or_404(store: Store, job_id: str) -> Job:
    j = store.get_job(job_id)
    if j is None:
        raise NotFound(f"no job with id {job_id!r}")
    return j


# ---- designs ------------------------------------------------------------------------


@designs.post("/designs", status_code=202, response_model=Accepted,
              responses={200: {"model": Accepted, "description": "replay of an Idempotency-Key"},
                         **responses(Conflict, BodyTooLarge, InvalidRequest)})
def submit_design(spec: TaskSpec, store: StoreDep, settings: SettingsDep, response: Response,
                  idempotency_key: Annotated[Optional[str], Header(max_length=200)] = None
                  ) -> Accepted:
    """Queue a design job for a task spec (202), or replay an Idempotency-Key (200)."""
    body = spec.model_dump(mode="json")
    d, created = store.create_design(body, settings.max_attempts, idempotency_key)
    if not created:
        if d.spec_hash != spec_hash(body):
            raise Conflict(f"Idempotency-Key {idempotency_key!r} was used for a different spec")
        response.status_code = 200
    return Accepted(id=d.id, job_id=d.job.id, status=d.job.status, links=links(d.id, d.job.id))


@designs.get("/designs", response_model=DesignPage, responses=responses(InvalidRequest))
def list_designs(store: StoreDep, limit: Annotated[int, Query(ge=1, le=100)] = 20,
                 offset: Annotated[int, Query(ge=0, le=2**31)] = 0) -> DesignPage:
    """Designs, newest first."""
    page, total = store.list_designs(limit, offset)
    items = [design_item(d) for d in page]
    nxt = f"/designs?limit={limit}&offset={offset + limit}" if offset + limit < total else None
    return DesignPage(items=items, total=total, limit=limit, offset=offset, next=nxt)


@designs.get("/designs/{design_id}", response_model=DesignView,
             responses=responses(NotFound, InvalidRequest))
def get_design(design_id: str, store: StoreDep) -> DesignView:
    """The spec summary, the job, and the result once done."""
    return design_view(_design_or_404(store, design_id))


# ---- artifacts ----------------------------------------------------------------------


def _download(store: Store, design_id: str, name: str, media_type: str) -> Response:
    d = store.get_design(design_id)
    if d is None:
        raise ArtifactNotReady(f"no design with id {design_id!r}")
    content = store.get_artifact(design_id, name)
    if content is None:
        if not d.job.status.terminal:
            raise ArtifactNotReady(f"design {design_id} is {d.job.status.value}; {name} is "
                                   "stored when its job succeeds")
        raise ArtifactNotReady(f"design {design_id} ended {d.job.status.value} without {name} "
                               f"(artifacts: {', '.join(d.artifacts) or 'none'})")
    disposition = f'attachment; filename="{design_id}-{name}"'
    return Response(content, media_type=media_type, headers={"Content-Disposition": disposition})


def _download_doc(*media_types: str) -> dict[int | str, dict[str, Any]]:
    content = {m: {"schema": {"type": "string"}} for m in media_types}
    return {200: {"content": content, "description": "the file, as an attachment"},
            **responses(ArtifactNotReady, InvalidRequest)}


@artifacts.get("/designs/{design_id}/urdf", response_class=Response,
               responses=_download_doc("application/xml"))
def get_urdf(design_id: str, store: StoreDep) -> Response:
    """The arm as URDF (``robot.urdf``)."""
    return _download(store, design_id, "robot.urdf", "application/xml")


@artifacts.get("/designs/{design_id}/srdf", response_class=Response,
               responses=_download_doc("application/xml"))
def get_srdf(design_id: str, store: StoreDep) -> Response:
    """The MoveIt SRDF (``robot.srdf``): group ``arm``, a state per TSL, allowed collisions."""
    return _download(store, design_id, "robot.srdf", "application/xml")


@artifacts.get("/designs/{design_id}/bom", response_class=Response,
               responses=_download_doc("application/json", "text/csv"))
def get_bom(design_id: str, store: StoreDep, format: Literal["json", "csv"] = "json") -> Response:
    """The bill of materials (``bom.json`` or ``bom.csv``)."""
    if format == "csv":
        return _download(store, design_id, "bom.csv", "text/csv")
    return _download(store, design_id, "bom.json", "application/json")


@artifacts.get("/designs/{design_id}/paths", response_class=Response,
               responses=_download_doc("application/json"))
def get_paths(design_id: str, store: StoreDep) -> Response:
    """The planned joint-space paths between the task locations (``paths.json``)."""
    return _download(store, design_id, "paths.json", "application/json")


# ---- jobs ---------------------------------------------------------------------------


@jobs.get("/jobs/{job_id}", response_model=JobView, responses=responses(NotFound, InvalidRequest))
def get_job(job_id: str, store: StoreDep) -> JobView:
    """Status, stage and progress of a design job."""
    return job_view(_job_or_404(store, job_id))


@jobs.post("/jobs/{job_id}/cancel", response_model=JobView,
           responses=responses(NotFound, Conflict, InvalidRequest))
def cancel_job(job_id: str, store: StoreDep) -> JobView:
    """Cancel a queued job now, or ask a running job's worker to stop (within seconds)."""
    job = store.request_cancel(job_id)
    if job is None:
        raise NotFound(f"no job with id {job_id!r}")
    if job.status.terminal and job.status is not JobStatus.cancelled:
        raise Conflict(f"job {job_id} already ended {job.status.value}")
    return job_view(job)


# ---- catalog and liveness -----------------------------------------------------------


@ops.get("/modules", response_model=dict[str, Any], tags=["catalog"])
def get_modules() -> dict[str, Any]:
    """The default module catalog (a spec's ``catalog`` is deep-merged over it)."""
    return default_catalog_dict()


@ops.get("/healthz", response_model=Health, tags=["ops"])
def healthz() -> Health:
    """Liveness: answers while the API process serves (touches no database)."""
    return Health(status="ok")
