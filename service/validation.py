"""Request bodies are parsed and validated off the event loop: :class:`Validator`.

Parsing and validating an 8 MB mesh holds the interpreter lock for seconds (pydantic's
validation is one call that never releases it), so a thread of the API process would still
stall every other request; a process of its own does not.  Every route that takes a large
body hands it here as bytes with a parser (a module-level function: ``check_spec``,
``check_plan``, ``check_mapping`` and :mod:`service.imports`' ``cobra_body`` and
``files_body``), which runs in the validation process and answers with what the store
writes (a :class:`~service.records.StoredSpec`, or a plan's JSON text), or an
:class:`Invalid` that the API raises as the 422; the API process never parses the body
itself.  Bodies under ``INLINE_BYTES`` are parsed in the calling thread (a round trip to the
child costs more than they do).
"""
from __future__ import annotations

import json
import multiprocessing as mp
import os
import threading
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from typing import Any, Callable, NamedTuple, Optional

from pydantic import ValidationError

from modsynth.engine.spec import TaskSpec
from modsynth.service.errors import FieldError, InvalidRequest, invalid_request
from modsynth.service.job_requests import MappingRequest, PlanRequest, RequestError, mapping_spec, plan_spec
from modsynth.service.records import StoredSpec, spec_hash, spec_summary

INLINE_BYTES = 64 * 1024


class Invalid(NamedTuple):
    """A 422 as plain data (it crosses the process boundary): message, (field, message) pairs."""

    message: str
    fields: list[tuple[str, str]]


def _parsed(parse: Callable[..., Any], raw: bytes, *args: Any) -> Any:
    """``parse(raw, *args)``, with an InvalidRequest it raises returned as :class:`Invalid`."""
    try:
        return parse(raw, *args)
    except InvalidRequest as e:
        return Invalid(e.message, [(f.field, f.message) for f in e.fields])


def stored_spec(body: dict) -> StoredSpec:
    """What the store writes of a validated spec (its JSON dict)."""
    return StoredSpec(text=json.dumps(body), hash=spec_hash(body), summary=spec_summary(body), name=body.get("name"))


def _model(model: Any, raw: bytes) -> Any:
    try:
        return model.model_validate_json(raw or b"null")
    except ValidationError as e:
        raise invalid_request(e.errors()) from None


def check_spec(raw: bytes) -> StoredSpec:
    """A ``POST /designs`` body: the spec validated and stored-ready."""
    return stored_spec(_model(TaskSpec, raw).model_dump(mode="json"))


def _not_fitting(e: RequestError) -> InvalidRequest:
    return InvalidRequest(f"the request does not fit the design: {e}",
                          [FieldError(field=f, message=m) for f, m in e.fields])


def check_plan(raw: bytes, design_spec: dict) -> str:
    """A ``POST /designs/{id}/plans`` body: the request's JSON text, once it fits the design."""
    body = _model(PlanRequest, raw)
    try:
        plan_spec(design_spec, body)
    except RequestError as e:
        raise _not_fitting(e) from None
    return json.dumps(body.model_dump(mode="json"))


def check_mapping(raw: bytes, design_spec: dict, dof: int) -> StoredSpec:
    """A ``POST /designs/{id}/mappings`` body: the revision's spec, stored-ready."""
    try:
        spec = mapping_spec(design_spec, dof, _model(MappingRequest, raw))
    except RequestError as e:
        raise _not_fitting(e) from None
    return stored_spec(spec.model_dump(mode="json"))


def _lower_priority() -> None:
    """In the child: yield the CPU to the API's event loop (as the workers do), and end when
    the API process ends, however it ends (:func:`service.lifetime.die_with_parent`)."""
    from modsynth.service.lifetime import die_with_parent

    os.nice(10)
    die_with_parent()


class Validator:
    """One validation process (niced), started on first use and replaced if it dies."""

    def __init__(self, processes: int = 1):
        self.processes = processes
        self._pool: Optional[ProcessPoolExecutor] = None
        self._lock = threading.Lock()

    def _executor(self) -> ProcessPoolExecutor:
        with self._lock:
            if self._pool is None:
                self._pool = ProcessPoolExecutor(self.processes, mp_context=mp.get_context("spawn"),
                                                 initializer=_lower_priority)
            return self._pool

    def run(self, parse: Callable[..., Any], raw: bytes, *args: Any) -> Any:
        """Blocking (call it from a thread): ``parse(raw, *args)`` where it cannot stall the
        API; its answer, or the InvalidRequest (422) it found."""
        if len(raw) < INLINE_BYTES:
            out = _parsed(parse, raw, *args)
        else:
            try:
                out = self._executor().submit(_parsed, parse, raw, *args).result()
            except BrokenProcessPool:  # the child died (killed, or out of memory): one more try in a new one
                with self._lock:
                    self._pool = None
                out = self._executor().submit(_parsed, parse, raw, *args).result()
        if isinstance(out, Invalid):
            raise InvalidRequest(out.message, [FieldError(field=f, message=m) for f, m in out.fields])
        return out

    def close(self) -> None:
        with self._lock:
            if self._pool is not None:
                self._pool.shutdown(wait=False, cancel_futures=True)
                self._pool = None


def json_body(model: type) -> dict[str, Any]:
    """The OpenAPI request body of a route that parses its JSON body itself (off the loop)."""
    return {"requestBody": {"required": True, "content": {"application/json": {
        "schema": {"$ref": f"#/components/schemas/{model.__name__}"}}}}}


def document_bodies(app: Any, *models: type) -> None:
    """Put the schemas of the bodies that routes parse themselves (off the loop, see
    :func:`json_body`) into the OpenAPI document's components, as FastAPI does for declared ones."""
    from pydantic.json_schema import models_json_schema

    make = app.openapi

    def openapi() -> dict[str, Any]:
        if app.openapi_schema is None:
            doc = make()
            _, defs = models_json_schema([(m, "validation") for m in models], ref_template="#/components/schemas/{model}")
            schemas = doc.setdefault("components", {}).setdefault("schemas", {})
            for name, schema in sorted(defs.get("$defs", {}).items()):
                schemas.setdefault(name, schema)
            doc["components"]["schemas"] = dict(sorted(schemas.items()))
        return app.openapi_schema
    app.openapi = openapi  # type: ignore[method-assign]
