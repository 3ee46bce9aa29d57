"""The bodies of ``POST /designs/{id}/plans`` and ``POST /designs/{id}/mappings`` (and of
``modsynth plan`` / ``modsynth remap``), and the task specs they make from a stored design.

Pure pydantic, like :mod:`engine.spec`, so the CLI and the worker can import it.

- A **plan** re-plans the stored arm for new ``task_locations`` (shaped like the spec's)
  among the design's obstacles, or ``obstacles`` when given: :func:`plan_spec` is the
  design's spec with those replaced (so its tolerances, margin, planner and catalog stay).
- A **mapping** maps the design's DH table to another ``catalog`` (merged over the default
  like ``spec.catalog``; ``null`` removes a key, e.g. ``{"actuators": {"L": null}}``):
  :func:`mapping_spec` is the design's spec with that catalog and ``dof_candidates`` the
  design's DoF.
"""
from __future__ import annotations

from typing import Optional

from pydantic import Field, ValidationError, model_validator

from modsynth.engine.modules.catalog import load_catalog
from modsynth.engine.spec import (MAX_OBSTACLES, MAX_TASK_LOCATIONS, Obstacle, TaskLocation, TaskSpec, _Model,
                                  error_field, fill_returns)


class PlanRequest(_Model):
    """New task locations for a designed arm, and optionally new obstacles."""

    task_locations: list[TaskLocation] = Field(min_length=1, max_length=MAX_TASK_LOCATIONS,
                                               description="the new TSLs, in the order to visit them")
    obstacles: Optional[list[Obstacle]] = Field(default=None, max_length=MAX_OBSTACLES,
                                                description="replaces the design's obstacles; null keeps them")

    _fill_returns = model_validator(mode="before")(classmethod(lambda cls, data: fill_returns(data)))


class MappingRequest(_Model):
    """Another module catalog for a design (merged over the default, see ``GET /modules``)."""

    catalog: dict = Field(description="the catalog, merged over the default one as a spec's catalog "
                                      "(JSON Merge Patch: null removes a key)")
    name: Optional[str] = Field(default=None, max_length=200, description="the revision's name")


class RequestError(ValueError):
    """A request that does not fit the stored design: ``fields`` as (dotted path, message)."""

    def __init__(self, fields: list[tuple[str, str]]):
        super().__init__("; ".join(f"{f}: {m}" for f, m in fields))
        self.fields = fields


def _validated(raw: dict, prefix: dict[str, str]) -> TaskSpec:
    """``raw`` as a TaskSpec; RequestError with the request's field names (``prefix`` maps
    a spec field to the request field it came from)."""
    try:
        return TaskSpec.model_validate(raw)
    except ValidationError as e:
        fields = []
        for err in e.errors():
            path, msg = error_field(err["loc"], err["msg"])
            head = path.split(".")[0]
            fields.append((prefix.get(head, head) + path[len(head):], msg))
        raise RequestError(fields) from None


def plan_spec(design_spec: dict, request: PlanRequest) -> TaskSpec:
    """The design's spec with the request's task locations (and obstacles when given).  A plan is
    point to point through them: the design's process paths are not part of it."""
    raw = dict(design_spec, task_locations=[t.model_dump(mode="json") for t in request.task_locations], paths=[])
    if request.obstacles is not None:
        raw["obstacles"] = [o.model_dump(mode="json") for o in request.obstacles]
    return _validated(raw, {})


def mapping_spec(design_spec: dict, dof: int, request: MappingRequest) -> TaskSpec:
    """The spec of a mapping's revision: the design's with the request's catalog, its DoF
    as the only candidate (and the request's name when given)."""
    try:
        cat = load_catalog(request.catalog)
    except ValueError as e:
        raise RequestError([(f.split(": ", 1)[0], f.split(": ", 1)[-1]) for f in str(e).split("; ")]) from None
    most = sum(cat.modules_in_series(v) for v in cat.actuators)
    if dof > most:
        raise RequestError([("catalog.actuators", f"the catalog builds at most {most} joints (epsilon + 1 "
                             f"modules per variant in series); the design has {dof}")])
    raw = dict(design_spec, catalog=request.catalog, dof_candidates=[dof])
    if request.name is not None:
        raw["name"] = request.name
    return _validated(raw, {"dof_candidates": "catalog"})
