"""The HTTP edge: FastAPI routes over :class:`service.store.Store`.

Routes parse, call one store function and return a response model.  Every error is a
:class:`ServiceError` rendered by one handler as :class:`ErrorBody`, and each route
declares its errors in ``responses=`` so they are part of the OpenAPI contract.
"""
from __future__ import annotations

from contextlib import asynccontextmanager
from datetime import datetime, timezone
from typing import Annotated, Any, AsyncIterator, Literal, Optional

from fastapi import Depends, FastAPI, Header, Query, Request, Response
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from pydantic import BaseModel, Field
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from service.catalog import default_catalog_dict
from service.jobs import Job, JobStatus
from service.settings import Settings
from service.spec import TaskSpec
from service.store import Design, Store, spec_hash

# ---- errors -------------------------------------------------------------------------


class FieldError(BaseModel):
    field: str = Field(description="dotted path of the offending field, e.g. task_locations.0.position")
    message: str


class ErrorBody(BaseModel):
    """The one shape of every error response."""

    code: str = Field(description="stable machine-readable error code")
    message: str
    fields: list[FieldError] = Field(default_factory=list)


class ServiceError(Exception):
    """The base of every error: an HTTP status and a stable ``code``."""

    status_code = 500
    code = "internal_error"

    def __init__(self, message: str, fields: Optional[list[FieldError]] = None):
        super().__init__(message)
        self.message, self.fields = message, fields or []

    def response(self) -> JSONResponse:
        body = ErrorBody(code=self.code, message=self.message, fields=self.fields)
        return JSONResponse(body.model_dump(), status_code=self.status_code)


class NotFound(ServiceError):
    """unknown id"""

    status_code, code = 404, "not_found"


class ArtifactNotReady(ServiceError):
    """unknown id, or the artifact does not exist (yet)"""

    status_code, code = 404, "artifact_not_available"


class InvalidRequest(ServiceError):
    """invalid request; `fields` names each offending field"""

    status_code, code = 422, "invalid_request"


class BodyTooLarge(ServiceError):
    """request body over the configured limit"""

    status_code, code = 413, "body_too_large"


class Conflict(ServiceError):
    """the request conflicts with the resource's state"""

    status_code, code = 409, "conflict"



def _errors(*classes: type[ServiceError]) -> dict[int | str, dict[str, Any]]:
    return {c.status_code: {"model": ErrorBody, "description": c.__doc__} for c in classes}



# ---- response models ----------------------------------------------------------------


class Links(BaseModel):
    design: str
    job: str
    cancel: str
    urdf: str
    bom: str
    paths: str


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


def _time(t: Optional[float]) -> Optional[datetime]:
    return None if t is None else datetime.fromtimestamp(t, timezone.utc)


def _links(d: Design) -> Links:
    base = f"/designs/{d.id}"
    return Links(design=base, job=f"/jobs/{d.job.id}", cancel=f"/jobs/{d.job.id}/cancel",
                 urdf=f"{base}/urdf", bom=f"{base}/bom?format=json", paths=f"{base}/paths")


def job_view(j: Job) -> JobView:
    return JobView(id=j.id, design_id=j.design_id, status=j.status, stage=j.stage,
                   progress=min(max(j.progress, 0.0), 1.0), attempts=j.attempts,
                   max_attempts=j.max_attempts, error=j.error, cancel_requested=j.cancel_requested,
                   created_at=_time(j.created_at), started_at=_time(j.started_at),
                   finished_at=_time(j.finished_at))


def design_view(d: Design) -> DesignView:
    s = d.spec
    summary = SpecSummary(name=s.get("name"), n_task_locations=len(s["task_locations"]),
                          n_obstacles=len(s.get("obstacles", [])), dof_candidates=s["dof_candidates"],
                          payload_kg=s["payload_kg"], seed=s["seed"])
    return DesignView(id=d.id, name=d.name, created_at=_time(d.created_at), status=d.job.status,
                      job=job_view(d.job), spec=summary, result=d.result,
                      artifacts=list(d.artifacts), links=_links(d))


# ---- the body limit -----------------------------------------------------------------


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


# ---- the app ------------------------------------------------------------------------


def get_store(request: Request) -> Store:
    return request.app.state.store


def get_settings(request: Request) -> Settings:
    return request.app.state.settings


StoreDep = Annotated[Store, Depends(get_store)]
SettingsDep = Annotated[Settings, Depends(get_settings)]


def _field_errors(exc: RequestValidationError) -> list[FieldError]:
    out = []
    for e in exc.errors():
        loc = [str(p) for p in e.get("loc", ())]
        if loc and loc[0] == "body":
            loc = loc[1:]
        out.append(FieldError(field=".".join(loc) or "(body)", message=e.get("msg", "invalid")))
    return out


def _install_handlers(app: FastAPI) -> None:
    @app.exception_handler(ServiceError)
    async def _service_error(_req: Request, exc: ServiceError) -> JSONResponse:
        return exc.response()

    @app.exception_handler(RequestValidationError)
    async def _invalid(_req: Request, exc: RequestValidationError) -> JSONResponse:
        fields = _field_errors(exc)
        msg = "; ".join(f"{f.field}: {f.message}" for f in fields)
        return InvalidRequest(f"invalid request: {msg}", fields).response()

    @app.exception_handler(StarletteHTTPException)
    async def _http(_req: Request, exc: StarletteHTTPException) -> JSONResponse:
        err = ServiceError(str(exc.detail))
        err.status_code, err.code = exc.status_code, f"http_{exc.status_code}"
        return err.response()


def create_app(settings: Optional[Settings] = None) -> FastAPI:
    """The FastAPI app.  The store is opened on startup (never at import time)."""
    settings = settings or Settings()

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        app.state.store = Store.open(settings.url())
        yield
        app.state.store.close()

    app = FastAPI(title="modsynth", version="0.1.0", lifespan=lifespan,
                  description="Design a custom modular robot arm for a set of task-space "
                              "locations among obstacles: submit a task spec, poll the job, "
                              "download the URDF, BOM and paths.")
    app.state.settings = settings
    app.add_middleware(BodyLimit, limit=settings.max_body_bytes)
    _install_handlers(app)
    _routes(app)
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
            **_errors(ArtifactNotReady, InvalidRequest)}


def _routes(app: FastAPI) -> None:
    @app.post("/designs", status_code=202, response_model=Accepted, tags=["designs"],
              responses={200: {"model": Accepted, "description": "replay of an Idempotency-Key"},
                         **_errors(Conflict, BodyTooLarge, InvalidRequest)})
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
        return Accepted(id=d.id, job_id=d.job.id, status=d.job.status, links=_links(d))

    @app.get("/designs", response_model=DesignPage, tags=["designs"], responses=_errors(InvalidRequest))
    def list_designs(store: StoreDep, limit: Annotated[int, Query(ge=1, le=100)] = 20,
                     offset: Annotated[int, Query(ge=0, le=2**31)] = 0) -> DesignPage:
        """Designs, newest first."""
        page, total = store.list_designs(limit, offset)
        items = [DesignItem(id=d.id, name=d.name, created_at=_time(d.created_at), status=d.job.status,
                            links=_links(d)) for d in page]
        nxt = f"/designs?limit={limit}&offset={offset + limit}" if offset + limit < total else None
        return DesignPage(items=items, total=total, limit=limit, offset=offset, next=nxt)

    @app.get("/designs/{design_id}", response_model=DesignView, tags=["designs"],
             responses=_errors(NotFound, InvalidRequest))
    def get_design(design_id: str, store: StoreDep) -> DesignView:
        """The spec summary, the job, and the result once done."""
        return design_view(_design_or_404(store, design_id))

    @app.get("/designs/{design_id}/urdf", response_class=Response, tags=["artifacts"],
             responses=_download_doc("application/xml"))
    def get_urdf(design_id: str, store: StoreDep) -> Response:
        """The arm as URDF (``robot.urdf``)."""
        return _download(store, design_id, "robot.urdf", "application/xml")

    @app.get("/designs/{design_id}/bom", response_class=Response, tags=["artifacts"],
             responses=_download_doc("application/json", "text/csv"))
    def get_bom(design_id: str, store: StoreDep,
                format: Literal["json", "csv"] = "json") -> Response:
        """The bill of materials (``bom.json`` or ``bom.csv``)."""
        if format == "csv":
            return _download(store, design_id, "bom.csv", "text/csv")
        return _download(store, design_id, "bom.json", "application/json")

    @app.get("/designs/{design_id}/paths", response_class=Response, tags=["artifacts"],
             responses=_download_doc("application/json"))
    def get_paths(design_id: str, store: StoreDep) -> Response:
        """The planned joint-space paths between the task locations (``paths.json``)."""
        return _download(store, design_id, "paths.json", "application/json")

    @app.get("/jobs/{job_id}", response_model=JobView, tags=["jobs"],
             responses=_errors(NotFound, InvalidRequest))
    def get_job(job_id: str, store: StoreDep) -> JobView:
        """Status, stage and progress of a design job."""
        return job_view(_job_or_404(store, job_id))

    @app.post("/jobs/{job_id}/cancel", response_model=JobView, tags=["jobs"],
              responses=_errors(NotFound, Conflict, InvalidRequest))
    def cancel_job(job_id: str, store: StoreDep) -> JobView:
        """Cancel a queued job now, or ask a running job's worker to stop (within seconds)."""
        job = store.request_cancel(job_id)
        if job is None:
            raise NotFound(f"no job with id {job_id!r}")
        if job.status.terminal and job.status is not JobStatus.cancelled:
            raise Conflict(f"job {job_id} already ended {job.status.value}")
        return job_view(job)

    @app.get("/modules", response_model=dict[str, Any], tags=["catalog"])
    def get_modules() -> dict[str, Any]:
        """The default module catalog (a spec's ``catalog`` is deep-merged over it)."""
        return default_catalog_dict()

    @app.get("/healthz", response_model=Health, tags=["ops"])
    def healthz() -> Health:
        """Liveness: answers while the API process serves (touches no database)."""
        return Health(status="ok")
