"""Pages to look at: the design viewer, the design's plots and the offline API docs.

The viewer and plots are drawn from what the store holds for a design (its spec,
``result.json``, ``robot.urdf``, ``paths.json``) by the engine modules
:mod:`worker.viewer` and :mod:`worker.plots`; this module only serves them.  A finished
design never changes, so its evaluation (:func:`worker.path_review.review_design`) and
PNGs are cached in the process.  ``/docs`` and ``/redoc`` load Swagger UI and ReDoc from
``service/static/docs`` (npm ``swagger-ui-dist`` and ``redoc``), not from a CDN.
"""
from __future__ import annotations

import threading
from collections import OrderedDict
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, Callable, Literal

from fastapi import APIRouter, Depends, Request, Response
from fastapi.openapi.docs import get_redoc_html, get_swagger_ui_html
from fastapi.responses import HTMLResponse

from service.errors import ArtifactNotReady, InvalidRequest, NotFound, responses
from service.store import Design, Store
from worker import plots  # the names only: matplotlib and the engine load with the first page

if TYPE_CHECKING:
    from worker.path_review import Review

STATIC = Path(__file__).resolve().parent / "static" / "docs"
DOC_FILES = {"swagger-ui-bundle.js": "text/javascript", "swagger-ui.css": "text/css",
             "redoc.standalone.js": "text/javascript", "favicon.png": "image/png"}
PlotName = Literal[plots.NAMES]

views = APIRouter(tags=["views"])
docs = APIRouter(include_in_schema=False)


def _store(request: Request) -> Store:
    return request.app.state.store


StoreDep = Annotated[Store, Depends(_store)]


class _Cache:
    """A small LRU of values computed per finished design (thread-safe)."""

    def __init__(self, size: int):
        self.size, self.items, self.lock = size, OrderedDict(), threading.Lock()

    def get(self, key: Any, make: Callable[[], Any]) -> Any:
        with self.lock:
            if key in self.items:
                self.items.move_to_end(key)
                return self.items[key]
        value = make()
        with self.lock:
            self.items[key] = value
            while len(self.items) > self.size:
                self.items.popitem(last=False)
        return value


_reviews, _pngs = _Cache(8), _Cache(32)


def _design(store: Store, design_id: str) -> Design:
    d = store.get_design(design_id)
    if d is None:
        raise NotFound(f"no design with id {design_id!r}")
    return d


def _review(store: Store, d: Design) -> Review:
    from worker.path_review import review_design

    def make() -> Review:
        arts = {n: store.get_artifact(d.id, n) for n in ("paths.json",) if n in d.artifacts}
        return review_design(d.spec, d.result, arts)
    if not d.job.status.terminal:  # not cached: the result is still to come
        return make()
    return _reviews.get((d.id, d.job.finished_at), make)


_viewer_doc = {200: {"content": {"text/html": {"schema": {"type": "string"}}},
                     "description": "the viewer page"}, **responses(NotFound, InvalidRequest)}


@views.get("/designs/{design_id}/viewer", response_class=Response, responses=_viewer_doc)
def get_viewer(design_id: str, store: StoreDep) -> HTMLResponse:
    """A 3D viewer of the design (three.js, served by this service; no CDN): the as-built
    arm, the obstacles, each TSL's frame and tolerance sphere, the planned motion with
    play/pause and a scrubber, the tool trace and the point of least clearance.  A design
    without a planned path shows its TSL poses; one without an arm its task."""
    from worker import viewer

    d = _design(store, design_id)
    urdf = store.get_artifact(d.id, "robot.urdf") if "robot.urdf" in d.artifacts else None
    page = viewer.viewer_html(_review(store, d), urdf, script_base="/viewer-assets/", status=d.job.status.value)
    return HTMLResponse(page)


@views.get("/designs/{design_id}/plots/{name}.png", response_class=Response,
           responses={200: {"content": {"image/png": {"schema": {"type": "string", "format": "binary"}}},
                            "description": f"a {plots.WIDTH_PX} x {plots.HEIGHT_PX} PNG"},
                      **responses(ArtifactNotReady, InvalidRequest)})
def get_plot(design_id: str, name: PlotName, store: StoreDep) -> Response:
    """A plot of the design: ``joints`` (angles and velocities with their limits),
    ``torques`` (gravity torque per joint against the nominal and maximum torque),
    ``clearance`` (along the path against the safety margin) or ``search`` (the DoF
    search trace)."""
    d = store.get_design(design_id)
    if d is None:
        raise ArtifactNotReady(f"no design with id {design_id!r}")
    if not d.job.status.terminal:
        raise ArtifactNotReady(f"design {design_id} is {d.job.status.value}; its plots are drawn when its job ends")
    rv = _review(store, d)
    why = plots.missing(rv, name)
    if why is not None:
        raise ArtifactNotReady(f"design {design_id} has no {name} plot: {why}")
    png = _pngs.get((d.id, d.job.finished_at, name), lambda: plots.render(rv, name))
    return Response(png, media_type="image/png")


@views.get("/viewer-assets/{name}", include_in_schema=False)
def get_viewer_asset(name: str) -> Response:
    from worker import viewer

    try:
        return Response(viewer.asset(name), media_type=viewer.ASSET_TYPES[name],
                        headers={"Cache-Control": "public, max-age=3600"})
    except KeyError:
        raise NotFound(f"no viewer asset {name!r}") from None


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
