"""The request dependencies of the routes: the store, the settings, the one ownership check
(:func:`owned_path_objects`), and a design or 404."""
from __future__ import annotations

from typing import Annotated

from fastapi import Depends, Request

from modsynth.service.auth import caller
from modsynth.service.errors import NotFound
from modsynth.service.settings import Settings
from modsynth.service.records import Design
from modsynth.service.store import Store

#: the path parameters that name a stored object, and what the 404 calls it
OBJECT_PARAMS = {"design_id": "design", "job_id": "job", "plan_id": "plan"}


def get_store(request: Request) -> Store:
    return request.app.state.store


def get_settings(request: Request) -> Settings:
    return request.app.state.settings


StoreDep = Annotated[Store, Depends(get_store)]
SettingsDep = Annotated[Settings, Depends(get_settings)]


def owned_path_objects(request: Request) -> None:
    """The one ownership check, a dependency of every guarded router (after
    :func:`service.auth.authenticate`): each object a route's path names (``design_id``,
    ``job_id``, ``plan_id``) must belong to the caller, else 404 as an unknown id.  A route
    cannot forget it: it runs before the route, from the path alone.  No query when
    authentication is off or the key is an admin's."""
    who = caller()
    if who.scope is None:
        return
    store: Store = request.app.state.store
    for param, what in OBJECT_PARAMS.items():
        value = request.path_params.get(param)
        if value is not None and store.owner_of(value, what) != (True, who.name):
            raise NotFound(f"no {what} with id {value!r}")


def design_or_404(store: Store, design_id: str, with_spec: bool = False) -> Design:
    """The design (its owner was checked by :func:`owned_path_objects`), or 404."""
    d = store.get_design(design_id, with_spec=with_spec)
    if d is None:
        raise NotFound(f"no design with id {design_id!r}")
    return d
