"""Dependencies of the routers, as `Annotated[..., Depends()]` aliases."""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, Request

from server.runner import JobRunner
from server.settings import Settings
from server.store import Store


def get_settings(request: Request) -> Settings:
    return request.app.state.settings


def get_store(request: Request) -> Store:
    return request.app.state.store


def get_runner(request: Request) -> JobRunner:
    return request.app.state.runner


SettingsDep = Annotated[Settings, Depends(get_settings)]
StoreDep = Annotated[Store, Depends(get_store)]
RunnerDep = Annotated[JobRunner, Depends(get_runner)]
