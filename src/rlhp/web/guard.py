"""The labelling server's defence against connections that hold it without asking anything.

uvicorn times a connection only after its first response, so a client that connects and sends
nothing (or half a request header, slowly) keeps its connection, and with it a place among the
server's connections, for ever. :class:`GuardedProtocol` gives every request a deadline for its
whole header (:data:`HEADER_SECONDS`) and a size (:data:`MAX_HEADER_BYTES`), and lets one client
address hold at most :data:`MAX_PER_CLIENT` connections: beyond, a new one is closed at once.
"""

from __future__ import annotations

import asyncio

from uvicorn.protocols.http.httptools_impl import HttpToolsProtocol

# A request's line and headers must arrive whole within this long of the first byte (or of the
# connection, for its first request).
HEADER_SECONDS = 10.0
# The request line and headers together (a page's requests send well under 2 KiB).
MAX_HEADER_BYTES = 32 * 1024
# Connections one client address may hold at once (a browser opens six or so).
MAX_PER_CLIENT = 64


def _response(status: str, text: str) -> bytes:
    body = text.encode() + b"\n"
    head = (
        f"HTTP/1.1 {status}\r\ncontent-type: text/plain; charset=utf-8\r\n"
        f"connection: close\r\ncontent-length: {len(body)}\r\n\r\n"
    )
    return head.encode() + body


_TOO_SLOW = _response("408 Request Timeout", "the request header came too slowly")
_TOO_LARGE = _response("431 Request Header Fields Too Large", "the request header is too large")


class GuardedProtocol(HttpToolsProtocol):
    """uvicorn's httptools protocol with a deadline and a size for each request's header, and
    a cap on one client's connections."""

    # Connections per client address, over every connection of this process's servers.
    per_client: dict[str, int] = {}

    def connection_made(self, transport: asyncio.Transport) -> None:  # type: ignore[override]
        super().connection_made(transport)
        self._timer: asyncio.TimerHandle | None = None
        self._header_bytes = 0
        self._tail = b""  # the last bytes seen, for a header's end split across reads
        self._counted: str | None = None
        address = self.client[0] if self.client else ""
        if GuardedProtocol.per_client.get(address, 0) >= MAX_PER_CLIENT:
            transport.close()
            return
        GuardedProtocol.per_client[address] = GuardedProtocol.per_client.get(address, 0) + 1
        self._counted = address
        self._arm()

    def connection_lost(self, exc: Exception | None) -> None:
        self._disarm()
        if self._counted is not None:
            left = GuardedProtocol.per_client.get(self._counted, 1) - 1
            if left > 0:
                GuardedProtocol.per_client[self._counted] = left
            else:
                GuardedProtocol.per_client.pop(self._counted, None)
            self._counted = None
        super().connection_lost(exc)

    def data_received(self, data: bytes) -> None:
        if self._timer is None and (self.cycle is None or self.cycle.response_complete):
            self._arm()  # the first bytes of the next request on this connection
            self._header_bytes, self._tail = 0, b""
        if self._timer is not None:  # inside a request's header: count it up to its end
            joined = self._tail + data
            end = joined.find(b"\r\n\r\n")
            self._header_bytes += len(data) if end < 0 else end + 4 - len(self._tail)
            self._tail = joined[-3:]
            if self._header_bytes > MAX_HEADER_BYTES:
                self._refuse(_TOO_LARGE)
                return
        super().data_received(data)

    def on_headers_complete(self) -> None:
        self._disarm()
        super().on_headers_complete()

    # -- the deadline -------------------------------------------------------------------------

    def _arm(self) -> None:
        self._disarm()
        self._timer = self.loop.call_later(HEADER_SECONDS, self._refuse, _TOO_SLOW)

    def _disarm(self) -> None:
        if self._timer is not None:
            self._timer.cancel()
            self._timer = None

    def _refuse(self, response: bytes) -> None:
        self._disarm()
        if not self.transport.is_closing():
            self.transport.write(response)
            self.transport.close()
