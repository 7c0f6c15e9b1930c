"""The light follow view's stream (server/live/lite.py): server-sent events of one
followed tab, or of a class's presenter, for static/follow.html."""

from __future__ import annotations

import asyncio
from collections.abc import AsyncIterator
from typing import Any

from fastapi import APIRouter, HTTPException, Query, Request
from fastapi.responses import StreamingResponse

from planner.contract.scenario import ScenarioError
from server.api.problems import responses
from server.live.lite import KEEPALIVE_S, STREAM_S, LiteFull, Subscriber, feed_for
from server.live.roles import Role
from server.session.classroom import ClassError

RETRY_MS = 1000  # the page's EventSource reconnects this soon after a stream ends
EVERY = Query(0, ge=0, le=5000, description="ms between two messages at least (0: each "
              "render tick's)")


def lite_router(live: Any) -> APIRouter:
    router = APIRouter(tags=["live"])

    async def stream(request: Request, role: Role, every_ms: int) -> StreamingResponse:
        server = live.server
        if server is None:
            raise HTTPException(503, "the live view is not running")
        from server.live.follow import hub_for

        try:
            hub = hub_for(server, role)
        except (ScenarioError, ClassError) as exc:
            text = "; ".join(exc.errors) if isinstance(exc, ScenarioError) else str(exc)
            raise HTTPException(404, text) from None
        feed = feed_for(hub)
        try:
            sub = feed.subscribe(asyncio.get_running_loop(), every_ms / 1000.0)
        except LiteFull as exc:
            raise HTTPException(503, f"{exc}: close some, or use the full view") from None
        return StreamingResponse(events(request, feed, sub), media_type="text/event-stream",
                                 headers={"Cache-Control": "no-store",
                                          "X-Accel-Buffering": "no"})

    @router.get("/live/follow/{session_id}/events", responses=responses(404, 503))
    async def follow_events(request: Request, session_id: str,
                            every_ms: int = EVERY) -> StreamingResponse:
        """A read-only stream of a live tab's world, runs and playback (server-sent
        events of JSON, one a render tick, or one every `every_ms` at most, the newest
        state; the light follow page draws them and asks for fewer when its device is
        busy). Each stream ends after an hour (the page reconnects)."""
        return await stream(request, Role("follow", session_id), every_ms)

    @router.get("/live/follow/class/{code}/events", responses=responses(404, 503))
    async def class_events(request: Request, code: str,
                           every_ms: int = EVERY) -> StreamingResponse:
        """As /live/follow/{session_id}/events, of whoever presents the class."""
        return await stream(request, Role("follow-class", code), every_ms)

    return router


async def events(request: Request, feed: Any, sub: Subscriber) -> AsyncIterator[str]:
    """The stream: each message the feed offers, the newest only when the page is slow;
    a comment line on a quiet stream (proxies keep it open); ends after STREAM_S."""
    loop = asyncio.get_running_loop()
    end = loop.time() + STREAM_S
    try:
        yield f"retry: {RETRY_MS}\n\n"
        while loop.time() < end:
            try:
                await asyncio.wait_for(sub.event.wait(), KEEPALIVE_S)
            except TimeoutError:
                yield ": quiet\n\n"
                continue
            sub.event.clear()
            msg = sub.take()
            if msg is not None:
                yield f"data: {msg}\n\n"
                if sub.every > 0:  # meanwhile the newest state gathers
                    await asyncio.sleep(sub.every)
            if await request.is_disconnected():
                break
    finally:
        feed.unsubscribe(sub)
