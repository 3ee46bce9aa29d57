"""Errors of the HTTP edge: one base class, one response shape, one set of handlers.

Each :class:`ServiceError` subclass has an HTTP status and a stable ``code``; routes
declare the ones they raise with :func:`responses` so they are in the OpenAPI document.
"""
from __future__ import annotations

import logging
import uuid
from typing import Any, Optional

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from pydantic import BaseModel, Field
from sqlalchemy.exc import DBAPIError
from starlette.exceptions import HTTPException as StarletteHTTPException

from modsynth.service.presence import DatabaseUnavailable
from modsynth.engine.spec import error_field

log = logging.getLogger("modsynth.api")
#: seconds a client should wait before retrying a 503
RETRY_AFTER_S = 5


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

    headers: dict[str, str] = {}

    def response(self) -> JSONResponse:
        body = ErrorBody(code=self.code, message=self.message, fields=self.fields)
        return JSONResponse(body.model_dump(), status_code=self.status_code, headers=self.headers or None)


class InternalError(ServiceError):
    """an unexpected error; the server log has the details under the reference in the message"""


class Unavailable(ServiceError):
    """the database cannot serve the request now; retry after `Retry-After` seconds"""

    status_code, code = 503, "unavailable"
    headers = {"Retry-After": str(RETRY_AFTER_S)}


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


class RequestTimeout(ServiceError):
    """the request body did not arrive within the body-read timeout"""

    status_code, code = 408, "request_timeout"


class Conflict(ServiceError):
    """the request conflicts with the resource's state"""

    status_code, code = 409, "conflict"



def responses(*classes: type[ServiceError]) -> dict[int | str, dict[str, Any]]:
    """The OpenAPI ``responses`` of a route that raises ``classes`` (and, as every route on
    the database may, ``Unavailable``)."""
    return {c.status_code: {"model": ErrorBody, "description": c.__doc__} for c in (*classes, Unavailable)}





def invalid_request(errors: list[Any]) -> InvalidRequest:
    """The 422 of a list of pydantic errors, each naming its field."""
    fields = _field_errors(errors)
    return InvalidRequest("invalid request: " + "; ".join(f"{f.field}: {f.message}" for f in fields), fields)


def _field_errors(errors: Any) -> list[FieldError]:
    out = []
    for e in errors:
        loc = [str(p) for p in e.get("loc", ())]
        if loc and loc[0] == "body":
            loc = loc[1:]
        if e.get("type") == "json_invalid":  # its location is a character offset, not a field
            where = f" at character {loc[0]}" if loc else ""
            out.append(FieldError(field="(body)", message=f"not valid JSON: {e.get('msg', 'invalid')}{where}"))
            continue
        field, message = error_field(loc, e.get("msg", "invalid"))
        out.append(FieldError(field=field, message=message))
    return out


def install_handlers(app: FastAPI) -> None:
    @app.exception_handler(ServiceError)
    async def _service_error(_req: Request, exc: ServiceError) -> JSONResponse:
        return exc.response()

    @app.exception_handler(RequestValidationError)
    async def _invalid(_req: Request, exc: RequestValidationError) -> JSONResponse:
        return invalid_request(exc.errors()).response()

    @app.exception_handler(DBAPIError)
    @app.exception_handler(DatabaseUnavailable)
    async def _database(req: Request, exc: Exception) -> JSONResponse:
        ref = uuid.uuid4().hex[:12]
        log.error("%s %s: database error (ref %s): %s", req.method, req.url.path, ref, exc)
        return Unavailable(f"the database cannot serve this request now (ref {ref}); retry later").response()

    @app.exception_handler(RecursionError)
    async def _nested(_req: Request, _exc: RecursionError) -> JSONResponse:
        return InvalidRequest("the request is nested too deeply", [FieldError(field="(body)",
                                                                            message="nested too deeply")]).response()

    @app.exception_handler(Exception)
    async def _internal(req: Request, exc: Exception) -> JSONResponse:
        ref = uuid.uuid4().hex[:12]  # the text of the exception stays in the log
        log.error("%s %s: internal error (ref %s)", req.method, req.url.path, ref, exc_info=exc)
        return InternalError(f"internal error (ref {ref}); the server log has the details").response()

    @app.exception_handler(StarletteHTTPException)
    async def _http(_req: Request, exc: StarletteHTTPException) -> JSONResponse:
        if exc.status_code == 400:  # the body did not parse (malformed, or nested past the parser's limit)
            return InvalidRequest("the body is not valid JSON (or is nested too deeply)",
                                  [FieldError(field="(body)", message="not valid JSON")]).response()
        err = ServiceError(str(exc.detail))
        err.status_code, err.code = exc.status_code, f"http_{exc.status_code}"
        return err.response()
