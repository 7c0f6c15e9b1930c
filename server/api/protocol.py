"""uvicorn's HTTP/1.1 protocol with a bound on the time to send a request's headers.

uvicorn's `timeout_keep_alive` runs only between requests, after a response: a
connection that opens and never sends a whole request line and headers (a slow or
stalled client, or thousands of them) kept a descriptor forever. Here each connection
gets `header_timeout_s` (AUV_HEADER_TIMEOUT_S) from its first byte, or from being
opened, to finish the headers of its request; then it is answered 408 and closed.
Bodies and responses are not affected; the keep-alive timeout still closes idle
connections between requests.
"""

from __future__ import annotations

import asyncio

import h11
from uvicorn.protocols.http.h11_impl import H11Protocol

_408 = (b"HTTP/1.1 408 Request Timeout\r\ncontent-type: text/plain; charset=utf-8\r\n"
        b"content-length: 44\r\nconnection: close\r\n\r\n"
        b"the request's headers took too long to come\n")


class HeaderTimeoutProtocol(H11Protocol):
    header_timeout_s: float = 10.0
    _header_timer: asyncio.TimerHandle | None = None

    def connection_made(self, transport: asyncio.Transport) -> None:  # type: ignore[override]
        super().connection_made(transport)
        self._arm()

    def data_received(self, data: bytes) -> None:
        super().data_received(data)
        if self._awaiting_headers():
            self._arm()  # a request has begun (or a new one, on a kept-alive connection)
        else:
            self._disarm()

    def connection_lost(self, exc: Exception | None) -> None:
        self._disarm()
        super().connection_lost(exc)

    def _awaiting_headers(self) -> bool:
        return self.conn.their_state is h11.IDLE and not self.transport.is_closing()

    def _arm(self) -> None:
        if self._header_timer is None:
            self._header_timer = self.loop.call_later(self.header_timeout_s, self._expire)

    def _disarm(self) -> None:
        if self._header_timer is not None:
            self._header_timer.cancel()
            self._header_timer = None

    def _expire(self) -> None:
        self._header_timer = None
        if not self._awaiting_headers():
            return
        if self.conn.our_state is h11.IDLE:  # no response of ours under way
            self.transport.write(_408)
        self.transport.close()


def header_timeout_protocol(seconds: float) -> type[HeaderTimeoutProtocol]:
    """The protocol class to give uvicorn (`uvicorn.run(app, http=...)`)."""
    return type("HeaderTimeoutProtocol", (HeaderTimeoutProtocol,), {"header_timeout_s": seconds})
