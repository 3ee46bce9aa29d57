"""The request dependencies of the routes: the store, the settings, a visible design or 404."""
from __future__ import annotations

from typing import Annotated

from fastapi import Depends, Request

from service.auth import caller
from service.errors import NotFound
from service.settings import Settings
from service.records import Design
from service.store import Store


def get_store(request: Request) -> Store:
    return request.app.state.store


def get_settings(request: Request) -> Settings:
    return request.app.state.settings


StoreDep = Annotated[Store, Depends(get_store)]
SettingsDep = Annotated[Settings, Depends(get_settings)]


def design_or_404(store: Store, design_id: str, with_spec: bool = False) -> Design:
    d = store.get_design(design_id, with_spec=with_spec)
    if d is None or not caller().may_see(d.owner):  # another key's design is as unknown
        raise NotFound(f"no design with id {design_id!r}")
    return d
