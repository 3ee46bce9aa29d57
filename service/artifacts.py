"""The artifact downloads of a design (URDF, SRDF, BOM, paths, result, the ZIP of them all),
each an attachment named after the design, and the helpers the export routes share."""
from __future__ import annotations

import io
import json
import re
import zipfile
from typing import Any, Literal, Optional

from fastapi import APIRouter, Request, Response

from modsynth.service.deps import StoreDep, design_or_404
from modsynth.service.errors import ArtifactNotReady, InvalidRequest, NotFound, responses
from modsynth.service.schemas import BomDoc, PathsDoc, ResultDoc
from modsynth.service.records import Design
from modsynth.service.store import Store

artifacts = APIRouter(tags=["artifacts"])


def download_name(d: Design, name: str) -> str:
    """The attachment's file name: the design's name made file-safe, then ``name``
    (``paper-case-3tsl-10-cubes-robot.urdf``); the design id when it has no name."""
    stem = re.sub(r"[^A-Za-z0-9._-]+", "-", d.name or "").strip("-.")[:80] or d.id
    return f"{stem}-{name}"


def attachment(d: Design, name: str, content: str | bytes, media_type: str) -> Response:
    disposition = f'attachment; filename="{download_name(d, name)}"'
    return Response(content, media_type=media_type, headers={"Content-Disposition": disposition})


def not_ready(d: Design, name: str) -> ArtifactNotReady:
    if not d.job.status.terminal:
        return ArtifactNotReady(f"design {d.id} is {d.job.status.value}; {name} is stored when its job ends")
    return ArtifactNotReady(f"design {d.id} ended {d.job.status.value} without {name} "
                            f"(artifacts: {', '.join(d.artifacts) or 'none'})")


def _download(store: Store, design_id: str, name: str, media_type: str) -> Response:
    d = design_or_404(store, design_id)
    content = store.get_artifact(design_id, name)
    if content is None:
        raise not_ready(d, name)
    return attachment(d, name, content, media_type)


def download_doc(*media_types: str, model: Optional[type] = None) -> dict[int | str, dict[str, Any]]:
    content = {m: {"schema": {"type": "string"}} for m in media_types if m != "application/json" or model is None}
    doc: dict[str, Any] = {"content": content, "description": "the file, as an attachment named after the design"}
    if model is not None:
        doc["model"] = model
    return {200: doc, **responses(NotFound, ArtifactNotReady, InvalidRequest)}


@artifacts.get("/designs/{design_id}/urdf", operation_id="getUrdf",
               summary="Download the URDF", response_class=Response,
               responses=download_doc("application/xml"))
def get_urdf(design_id: str, store: StoreDep) -> Response:
    """The arm as URDF (``robot.urdf``)."""
    return _download(store, design_id, "robot.urdf", "application/xml")


@artifacts.get("/designs/{design_id}/srdf", operation_id="getSrdf",
               summary="Download the SRDF", response_class=Response,
               responses=download_doc("application/xml"))
def get_srdf(design_id: str, store: StoreDep) -> Response:
    """The MoveIt SRDF (``robot.srdf``): group ``arm``, a state per TSL, allowed collisions."""
    return _download(store, design_id, "robot.srdf", "application/xml")


@artifacts.get("/designs/{design_id}/bom", operation_id="getBom",
               summary="Download the bill of materials (JSON or CSV)", response_class=Response,
               responses=download_doc("application/json", "text/csv", model=BomDoc))
def get_bom(design_id: str, store: StoreDep, format: Literal["json", "csv"] = "json") -> Response:
    """The bill of materials (``bom.json`` or ``bom.csv``; lengths to the mm, masses to the
    gram, ``mass_assumed`` as yes/no in the CSV)."""
    if format == "csv":
        return _download(store, design_id, "bom.csv", "text/csv")
    return _download(store, design_id, "bom.json", "application/json")


@artifacts.get("/designs/{design_id}/paths", operation_id="getPaths",
               summary="Download the planned paths (paths.json)", response_class=Response,
               responses=download_doc("application/json", model=PathsDoc))
def get_paths(design_id: str, store: StoreDep) -> Response:
    """The planned joint-space paths between the task locations (``paths.json``)."""
    return _download(store, design_id, "paths.json", "application/json")


@artifacts.get("/designs/{design_id}/result", operation_id="getResult",
               summary="Download result.json", response_class=Response,
               responses=download_doc("application/json", model=ResultDoc))
def get_result(design_id: str, store: StoreDep) -> Response:
    """``result.json`` once the job is done (succeeded or infeasible)."""
    d = design_or_404(store, design_id)
    if d.result is None:
        raise not_ready(d, "result.json")
    return attachment(d, "result.json", json.dumps(d.result, indent=2), "application/json")


@artifacts.get("/designs/{design_id}/artifacts.zip", operation_id="getArtifactsZip",
               summary="Download every file of a design as a ZIP", response_class=Response,
               responses=download_doc("application/zip"))
def get_archive(design_id: str, store: StoreDep, request: Request) -> Response:
    """Every file of a done design in one ZIP, the same files as ``modsynth design --out``
    writes: ``result.json``, the artifacts, ``spec.json``, ``viewer.html`` (one file) and
    ``plots/*.png`` (the last two drawn by the server's page renderer, when it has one)."""
    d = design_or_404(store, design_id, with_spec=True)
    if d.result is None:
        raise not_ready(d, "result.json")
    arts = {name: store.get_artifact(design_id, name) or "" for name in d.artifacts}
    pages = getattr(request.app.state, "pages", None)
    files = (pages.files(d.spec, d.result, arts, (d.id, d.job.finished_at)) if pages is not None else
             {"result.json": json.dumps(d.result, indent=2), **arts, "spec.json": json.dumps(d.spec, indent=2)})
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        for name, content in files.items():
            z.writestr(name, content)
    return attachment(d, "artifacts.zip", buf.getvalue(), "application/zip")
