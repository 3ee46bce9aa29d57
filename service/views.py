"""Pages to look at: the design viewer, the design's plots and the offline API docs.

The viewer and plots are drawn from what the store holds for a design (its spec,
``result.json``, ``robot.urdf``, ``paths.json``) by a :class:`PagesRenderer`: the service
does not import the engine, so ``modsynth serve`` passes one in
(:class:`worker.pages.DesignPages`, which also caches finished designs) as
``create_app(pages=...)``.  This module only serves.  ``/docs`` and ``/redoc`` load
Swagger UI and ReDoc from ``service/static/docs`` (npm ``swagger-ui-dist`` and
``redoc``), not from a CDN.
"""
from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any, Callable, Hashable, Literal, Mapping, Optional, Protocol

from fastapi import APIRouter, Depends, Query, Request, Response
from fastapi.openapi.docs import get_redoc_html, get_swagger_ui_html
from fastapi.responses import HTMLResponse

from modsynth.service.deps import design_or_404
from modsynth.service.errors import ArtifactNotReady, InvalidRequest, NotFound, responses
from modsynth.service.schemas import PLOT_NAMES
from modsynth.service.records import Design
from modsynth.service.store import Store

STATIC = Path(__file__).resolve().parent / "static" / "docs"
DOC_FILES = {"swagger-ui-bundle.js": "text/javascript", "swagger-ui.css": "text/css",
             "redoc.standalone.js": "text/javascript", "favicon.png": "image/png"}
PlotName = Literal[PLOT_NAMES]

views = APIRouter(tags=["views"])
docs = APIRouter(include_in_schema=False)
assets = APIRouter(include_in_schema=False)  # the viewer's scripts: no data, served without a key


class PagesRenderer(Protocol):
    """Draws a stored design's pages (see :class:`worker.pages.DesignPages`)."""

    def viewer_html(self, spec: dict, result: Optional[dict], artifacts: Mapping[str, str], status: str,
                    script_base: str, cache_key: Optional[Hashable] = None) -> str: ...

    def plot_missing(self, spec: dict, result: Optional[dict], artifacts: Mapping[str, str], name: str,
                     cache_key: Optional[Hashable] = None) -> Optional[str]: ...

    def plot_png(self, spec: dict, result: Optional[dict], artifacts: Mapping[str, str], name: str,
                 cache_key: Optional[Hashable] = None) -> bytes: ...

    def files(self, spec: dict, result: dict, artifacts: Mapping[str, str],
              cache_key: Optional[Hashable] = None) -> dict[str, str | bytes]: ...

    def asset(self, name: str) -> tuple[bytes, str]: ...


def _store(request: Request) -> Store:
    return request.app.state.store


def engine_part(attr: str, missing: str) -> Callable[[Request], Any]:
    """A dependency: ``app.state.<attr>`` (an engine object ``create_app`` was given), or a
    404 with ``missing`` when the app was created without it."""
    def get(request: Request) -> Any:
        part = getattr(request.app.state, attr, None)
        if part is None:
            raise ArtifactNotReady(missing)
        return part
    return get


_pages = engine_part("pages", "this server draws no pages: it was created without a renderer "
                              "(`modsynth serve` provides one)")


StoreDep = Annotated[Store, Depends(_store)]
PagesDep = Annotated[PagesRenderer, Depends(_pages)]


def _stored(store: Store, d: Design) -> tuple[dict, Optional[dict], dict[str, str], Optional[Hashable]]:
    """(spec, result, the artifacts the pages use, cache key: None until the job ends)."""
    arts = {n: store.get_artifact(d.id, n) for n in ("robot.urdf", "paths.json") if n in d.artifacts}
    key = (d.id, d.job.finished_at) if d.job.status.terminal else None
    return d.spec, d.result, arts, key


_viewer_doc = {200: {"content": {"text/html": {"schema": {"type": "string"}}},
                     "description": "the viewer page"}, **responses(NotFound, InvalidRequest)}


@views.get("/designs/{design_id}/viewer", operation_id="getViewer",
           summary="Open the 3-D viewer of a design", response_class=Response, responses=_viewer_doc)
def get_viewer(design_id: str, store: StoreDep, pages: PagesDep,
               still: Annotated[Optional[str], Query(description="present (any value): the page does not "
                                                                 "start playing the path on load")] = None
               ) -> HTMLResponse:
    """A 3D viewer of the design (three.js, served by this service; no CDN): the as-built
    arm, the obstacles, each TSL's frame and tolerance sphere, the planned motion with
    play/pause and a scrubber, the tool trace and the point of least clearance.  A design
    without a planned path shows its TSL poses; one without an arm its task."""
    d = design_or_404(store, design_id, with_spec=True)
    spec, result, arts, key = _stored(store, d)
    return HTMLResponse(pages.viewer_html(spec, result, arts, d.job.status.value, "/viewer-assets/", key))


@views.get("/designs/{design_id}/plots/{name}.png", operation_id="getPlot",
           summary="Get a plot of a design (PNG)", response_class=Response,
           responses={200: {"content": {"image/png": {"schema": {"type": "string", "format": "binary"}}},
                            "description": "a 1200 x 800 PNG"},
                      **responses(ArtifactNotReady, InvalidRequest)})
def get_plot(design_id: str, name: PlotName, store: StoreDep, pages: PagesDep) -> Response:
    """A plot of the design: ``joints`` (angles and velocities with their limits),
    ``torques`` (gravity torque per joint against the nominal and maximum torque),
    ``clearance`` (along the path against the safety margin) or ``search`` (the DoF
    search trace)."""
    d = store.get_design(design_id)
    if d is None:
        raise ArtifactNotReady(f"no design with id {design_id!r}")
    if not d.job.status.terminal:
        raise ArtifactNotReady(f"design {design_id} is {d.job.status.value}; its plots are drawn when its job ends")
    spec, result, arts, key = _stored(store, d)
    why = pages.plot_missing(spec, result, arts, name, key)
    if why is not None:
        raise ArtifactNotReady(f"design {design_id} has no {name} plot: {why}")
    return Response(pages.plot_png(spec, result, arts, name, key), media_type="image/png")


@assets.get("/viewer-assets/{name}")
def get_viewer_asset(name: str, pages: PagesDep) -> Response:
    try:
        content, media_type = pages.asset(name)
    except KeyError:
        raise NotFound(f"no viewer asset {name!r}") from None
    return Response(content, media_type=media_type, headers={"Cache-Control": "public, max-age=3600"})


@docs.get("/static/docs/{name}")
def get_doc_asset(name: str) -> Response:
    if name not in DOC_FILES:
        raise NotFound(f"no docs asset {name!r}")
    return Response((STATIC / name).read_bytes(), media_type=DOC_FILES[name],
                    headers={"Cache-Control": "public, max-age=3600"})


@docs.get("/docs")
def swagger_ui(request: Request) -> HTMLResponse:
    app = request.app
    return get_swagger_ui_html(openapi_url=app.openapi_url, title=f"{app.title} - Swagger UI",
                               swagger_js_url="/static/docs/swagger-ui-bundle.js",
                               swagger_css_url="/static/docs/swagger-ui.css",
                               swagger_favicon_url="/static/docs/favicon.png",
                               swagger_ui_parameters={"validatorUrl": None})  # no badge from swagger.io


@docs.get("/redoc")
def redoc(request: Request) -> HTMLResponse:
    app = request.app
    return get_redoc_html(openapi_url=app.openapi_url, title=f"{app.title} - ReDoc",
                          redoc_js_url="/static/docs/redoc.standalone.js",
                          redoc_favicon_url="/static/docs/favicon.png", with_google_fonts=False)
