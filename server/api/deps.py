"""Dependencies of the routers, as `Annotated[..., Depends()]` aliases."""

from __future__ import annotations

import hmac
from typing import Annotated

from fastapi import Depends, Header, Request

from server.api.problems import FieldError, ProblemError
from server.jobs.runner import JobRunner
from server.jobs.store import Store
from server.settings import Settings


def get_settings(request: Request) -> Settings:
    return request.app.state.settings


def get_store(request: Request) -> Store:
    return request.app.state.store


def get_runner(request: Request) -> JobRunner:
    return request.app.state.runner


SettingsDep = Annotated[Settings, Depends(get_settings)]
StoreDep = Annotated[Store, Depends(get_store)]
RunnerDep = Annotated[JobRunner, Depends(get_runner)]


def require_token(
    settings: SettingsDep,
    authorization: Annotated[str | None, Header(
        max_length=1000, description="`Bearer <AUV_API_TOKEN>`, when the server has a "
        "token (creating and cancelling jobs).")] = None,
) -> None:
    """With AUV_API_TOKEN set, job creation and cancellation need `Authorization: Bearer
    <token>`; without it (the loopback default) anyone who reaches the server may."""
    if settings.api_token is None:
        return
    expected = settings.api_token.get_secret_value().encode()
    scheme, _, given = (authorization or "").partition(" ")
    if scheme.lower() != "bearer" or not hmac.compare_digest(given.strip().encode(), expected):
        msg = ("this server needs its token to create or cancel jobs: send "
               "'Authorization: Bearer <AUV_API_TOKEN>'")
        raise ProblemError(401, msg, [FieldError(field="header.authorization", message=msg)],
                           headers={"WWW-Authenticate": "Bearer"})
