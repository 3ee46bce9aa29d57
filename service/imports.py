"""Design requests in other shapes than the JSON task spec, converted to one before queueing.

- ``POST /designs/cobra``: a CoBRA task (``application/vnd.cobra.task+json`` or
  ``application/json``), or ``multipart/form-data`` with the part ``task`` (the task
  JSON), an optional part ``options`` (a partial task spec of design settings:
  dof_candidates, bounds, time_limit_s, ...) and one file part per mesh file the task
  names (matched by file name), converted by :mod:`engine.importers.cobra`.
- ``POST /designs/files``: ``multipart/form-data`` with the part ``spec`` (a task spec
  whose mesh obstacles may name a ``file`` [+ ``scale``] instead of inline vertices and
  faces) and one file part per mesh file (STL, OBJ, PLY; matched by file name), with the
  limits of inline meshes.

The converters are the engine's (:class:`worker.task_imports.TaskImports`), which
``modsynth serve`` gives ``create_app`` as ``importer``: the service imports no engine
stage.  The whole body (multipart parsing, conversion, validation) is handled in the
validation process (:class:`service.validation.Validator`), never on the event loop.  Every
problem is a 422 naming the element or field.
"""
from __future__ import annotations

import asyncio
import json
from typing import Any, AsyncIterator, Callable

from pydantic import ValidationError
from starlette.concurrency import run_in_threadpool
from starlette.datastructures import Headers, UploadFile
from starlette.formparsers import MultiPartParser
from fastapi import Request

from modsynth.service.errors import FieldError, InvalidRequest
from modsynth.engine.spec import TaskSpec, error_field
from modsynth.service.records import StoredSpec
from modsynth.service.validation import stored_spec
from modsynth.service.views import engine_part

_importer = engine_part("importer", "this server imports no task files: it was created without an importer "
                                    "(`modsynth serve` provides one)")

COBRA_MEDIA_TYPE = "application/vnd.cobra.task+json"
_JSON = {"type": "object", "additionalProperties": True}


def _files_schema(first: str, doc: str) -> dict:
    return {"type": "object", "required": [first], "additionalProperties": {"type": "string", "format": "binary"},
            "properties": {first: {"type": "string", "description": doc}}}


COBRA_BODY = {"requestBody": {"required": True, "content": {
    COBRA_MEDIA_TYPE: {"schema": {**_JSON, "description": "a CoBRA task file (header, obstacles, constraints, goals)"}},
    "application/json": {"schema": {**_JSON, "description": "a CoBRA task file"}},
    "multipart/form-data": {"schema": {**_files_schema("task", "the CoBRA task JSON"), "properties": {
        "task": {"type": "string", "description": "the CoBRA task JSON"},
        "options": {"type": "string", "description": "JSON partial task spec of design settings"}}}}}}}
FILES_BODY = {"requestBody": {"required": True, "content": {
    "multipart/form-data": {"schema": _files_schema(
        "spec", "the task spec JSON; a mesh obstacle may give {file, scale} instead of vertices and faces")}}}}


def _invalid(message: str) -> InvalidRequest:
    field, _, msg = message.partition(": ")
    return InvalidRequest(f"invalid request: {message}", [FieldError(field=field if msg else "(body)",
                                                                     message=msg or message)])


def _json(text: Any, what: str) -> Any:
    try:
        return json.loads(text)
    except (TypeError, ValueError) as e:
        raise _invalid(f"{what}: not valid JSON: {e}")


def _form(content_type: str, raw: bytes, first: str) -> tuple[Any, dict[str, Any], dict[str, bytes]]:
    """(the JSON of part ``first``, the other text parts as JSON, the file parts by file name)
    of a multipart body (Starlette's parser, run to the end here: no event loop is involved)."""
    async def stream() -> AsyncIterator[bytes]:
        yield raw

    async def parse() -> list[tuple[str, Any]]:
        form = await MultiPartParser(Headers({"content-type": content_type}), stream(), max_files=1000,
                                     max_fields=100).parse()
        return [(k, (v.filename, await v.read()) if isinstance(v, UploadFile) else v) for k, v in form.multi_items()]

    try:
        items = asyncio.run(parse())
    except Exception as e:  # malformed multipart bodies raise several types
        raise _invalid(f"(body): not a valid multipart/form-data body: {e}")
    texts: dict[str, Any] = {}
    files: dict[str, bytes] = {}
    for key, value in items:
        if isinstance(value, tuple):
            filename, data = value
            if key in (first, "options"):
                texts[key] = data.decode("utf-8", "replace")
            else:
                files[filename or key] = data
        else:
            texts[key] = value
    if first not in texts:
        raise _invalid(f"{first}: missing multipart part {first!r}")
    unknown = sorted(set(texts) - {first, "options"})
    if unknown:
        raise _invalid(f"{unknown[0]}: unknown multipart part (mesh files must be file parts)")
    return _json(texts[first], first), {k: _json(v, k) for k, v in texts.items() if k != first}, files


def _validated(raw: Any) -> StoredSpec:
    try:
        return stored_spec(TaskSpec.model_validate(raw).model_dump(mode="json"))
    except ValidationError as e:
        fields = [FieldError(field=f, message=m) for f, m in (error_field(x["loc"], x["msg"]) for x in e.errors())]
        raise InvalidRequest("invalid request: " + "; ".join(f"{f.field}: {f.message}" for f in fields), fields)


def _convert(fn: Callable[[], dict], errors: tuple) -> dict:
    try:
        return fn()
    except errors as e:
        raise _invalid(str(e))


def _kind(content_type: str) -> str:
    return content_type.split(";")[0].strip().lower()


def cobra_body(raw: bytes, content_type: str, importer: Any) -> StoredSpec:
    """A ``POST /designs/cobra`` body: the spec it converts to, validated (run by
    :class:`service.validation.Validator`, off the event loop)."""
    kind = _kind(content_type)
    if kind == "multipart/form-data":
        task, extra, files = _form(content_type, raw, "task")
    elif kind in (COBRA_MEDIA_TYPE, "application/json"):
        task, extra, files = _json(raw, "(body)"), {}, {}
    else:
        raise _invalid(f"(body): content type {kind or 'none'!r} is not accepted: send {COBRA_MEDIA_TYPE}, "
                       "application/json or multipart/form-data")
    return _validated(_convert(lambda: importer.cobra(task, files, extra.get("options")), importer.errors))


def files_body(raw: bytes, content_type: str, importer: Any) -> StoredSpec:
    """A ``POST /designs/files`` body: the spec with its meshes inlined, validated."""
    kind = _kind(content_type)
    if kind != "multipart/form-data":
        raise _invalid(f"(body): content type {kind or 'none'!r} is not accepted: send multipart/form-data")
    spec, extra, files = _form(content_type, raw, "spec")
    if extra:
        raise _invalid(f"{sorted(extra)[0]}: unknown multipart part")
    return _validated(_convert(lambda: importer.with_files(spec, files), importer.errors))


async def import_body(request: Request, parse: Callable[[bytes, str, Any], StoredSpec]) -> StoredSpec:
    """Run ``parse`` (:func:`cobra_body` or :func:`files_body`) on the request's body in the
    validation process (or a thread, for a small body)."""
    importer = _importer(request)
    return await run_in_threadpool(request.app.state.validator.run, parse, await request.body(),
                                   request.headers.get("content-type", ""), importer)
