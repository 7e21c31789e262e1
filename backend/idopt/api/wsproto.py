"""uvicorn's websocket protocol with a bound on what a client that stops reading can cost.

A client that stops reading at the TCP level fills its socket buffers; uvicorn then waits for
the transport to become writable before every send, so the stream's coroutine (and its close)
would wait for ever, and a connection that uvicorn closes (a keepalive ping unanswered, the
stream's end) stays open as long as its buffer is not flushed: for ever. This protocol bounds
the memory (a fixed socket send buffer and transport high-water mark per connection) and the
time: a send that cannot start within ``send_timeout`` seconds queues the close frame (code
4008, "too slow") and ends the stream (the application sees a disconnect); and any connection
that is closing is aborted ``grace`` seconds later if the client has not taken what was sent.
"""

from __future__ import annotations

import asyncio
import contextlib
import socket
from typing import Any, ClassVar

from uvicorn.protocols.utils import ClientDisconnected
from uvicorn.protocols.websockets.websockets_sansio_impl import WebSocketsSansIOProtocol

TOO_SLOW = 4008


class BoundedWebSocketProtocol(WebSocketsSansIOProtocol):
    send_timeout: ClassVar[float] = 10.0
    grace: ClassVar[float] = 2.0
    #: bytes the kernel and the transport may each hold for one client
    send_buffer: ClassVar[int] = 256 * 1024
    _abort: asyncio.TimerHandle | None = None

    def connection_made(self, transport: Any) -> None:
        super().connection_made(transport)
        sock = transport.get_extra_info("socket")
        if sock is not None:
            with contextlib.suppress(OSError):
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, self.send_buffer)
        transport.set_write_buffer_limits(high=self.send_buffer)

    async def send(self, message: Any) -> None:
        if (
            message["type"] in ("websocket.send", "websocket.close")
            and self.handshake_complete
            and not self.writable.is_set()
        ):
            try:
                await asyncio.wait_for(self.writable.wait(), self.send_timeout)
            except TimeoutError:
                self.too_slow()
                raise ClientDisconnected() from None
        await super().send(message)

    def too_slow(self) -> None:
        """Close with 4008 behind what is queued, and abort the connection after the grace."""
        if not self.close_sent and not self.transport.is_closing():
            self.conn.send_close(TOO_SLOW, f"client too slow: nothing read for {self.send_timeout:g} s")
            self.transport.write(b"".join(self.conn.data_to_send()))
            self.close_sent = True
        self.logger.warning(
            '%s - "WebSocket %s" closed: the client read nothing for %g s', self.peer(), self.path(), self.send_timeout
        )
        self.abort_later()

    def keepalive_timeout(self) -> None:
        super().keepalive_timeout()
        self.abort_later()

    async def run_asgi(self) -> None:
        try:
            await super().run_asgi()
        finally:
            self.abort_later()

    def abort_later(self) -> None:
        """Abort the connection in ``grace`` seconds unless it has ended by then."""
        if self._abort is None and not self.disconnected:
            self._abort = self.loop.call_later(self.grace, self._abort_if_open)

    def _abort_if_open(self) -> None:
        if not self.disconnected:
            self.logger.warning(
                '%s - "WebSocket %s" aborted: the client took nothing for %g s after the close',
                self.peer(),
                self.path(),
                self.grace,
            )
            self.transport.abort()

    def peer(self) -> str:
        return f"{self.client[0]}:{self.client[1]}" if self.client else "?"

    def path(self) -> str:
        return self.scope.get("path", "?") if hasattr(self, "scope") else "?"

    def connection_lost(self, exc: Exception | None) -> None:
        if self._abort is not None:
            self._abort.cancel()
        super().connection_lost(exc)


def protocol(send_timeout: float, send_buffer: int = 256 * 1024, grace: float = 2.0) -> type[BoundedWebSocketProtocol]:
    """The protocol class with these bounds (uvicorn instantiates the class it is given)."""
    return type(
        "IdoptWebSocketProtocol",
        (BoundedWebSocketProtocol,),
        {"send_timeout": send_timeout, "send_buffer": send_buffer, "grace": grace},
    )


__all__ = ["BoundedWebSocketProtocol", "protocol"]
