"""The live view's front door: who may connect to the Foxglove bridge (no rclpy here).

foxglove-sdk's WebSocket server checks no ``Origin`` header, so any web page open in the lab's
browser can connect to ``ws://127.0.0.1:PORT``, and it speaks only the ``foxglove.sdk.v1``
subprotocol. :class:`Gate` listens on the bridge's port instead and relays each admitted
client, frame for frame, to the SDK server:

* **Origin**: a client that sends an ``Origin`` header (every browser page does) is refused
  with HTTP 403 unless that origin is in ``allowed_origins``; local tools that send none (the
  Foxglove desktop app, scripts) are admitted. :class:`Admission` decides.
* **Token** (optional): with a token set, a client must give it as ``?token=...`` in the URL;
  compared in constant time.
* **Subprotocols**: ``foxglove.sdk.v1`` and the older ``foxglove.websocket.v1`` (the same
  messages under their former name); the relay speaks ``foxglove.sdk.v1`` to the SDK.

The SDK server itself listens on another loopback port over TLS, with a certificate made at
start and trusted only by the gate (:func:`acld_bringup.certificates.self_signed`): a browser page that finds
that port cannot complete a handshake with an unknown certificate, so the gate is the only way
in.
"""

from __future__ import annotations

import asyncio
import hmac
import logging
import ssl
import tempfile
import threading
from collections.abc import Iterable
from dataclasses import dataclass, field
from http import HTTPStatus
from pathlib import Path
from urllib.parse import parse_qs, urlsplit

from websockets.asyncio.client import connect
from websockets.asyncio.server import serve
from websockets.exceptions import ConnectionClosed

#: Subprotocols a client may offer, in order of preference.
SUBPROTOCOLS = ("foxglove.sdk.v1", "foxglove.websocket.v1")
#: The one foxglove-sdk 0.30 accepts.
UPSTREAM_SUBPROTOCOL = "foxglove.sdk.v1"
#: Longest wait for the SDK server to accept the relay's connection, s.
UPSTREAM_TIMEOUT_S = 5.0
#: The websockets library logs every failed handshake with a traceback; the gate counts its
#: refusals instead.
_QUIET = logging.getLogger("acld.foxglove_gate")
_QUIET.addHandler(logging.NullHandler())
_QUIET.propagate = False


@dataclass(frozen=True)
class Admission:
    """Who may connect.

    Parameters
    ----------
    allowed_origins : iterable of str
        ``Origin`` values admitted (``http://localhost:8080``); empty: only clients without an
        Origin header.
    token : str
        Required as the ``token`` query parameter when not empty.
    """

    allowed_origins: frozenset[str] = frozenset()
    token: str = ""

    @classmethod
    def of(cls, allowed_origins: Iterable[str] = (), token: str = "") -> Admission:
        return cls(frozenset(o for o in allowed_origins if o), str(token))

    def refusal(self, origin: str | None, path: str) -> str | None:
        """Why a handshake with header ``origin`` (None: none sent) for ``path`` is refused, or
        None when it is admitted."""
        if origin is not None and origin not in self.allowed_origins:
            allowed = ", ".join(sorted(self.allowed_origins)) or "none"
            return f"origin {origin!r} is not allowed (allowed_origins: {allowed})"
        if self.token:
            given = parse_qs(urlsplit(path).query).get("token", [""])[0]
            if not hmac.compare_digest(given.encode(), self.token.encode()):
                return "a token is required: connect to ws://HOST:PORT/?token=TOKEN"
        return None


def trusting(cert_pem: bytes) -> ssl.SSLContext:
    """A client TLS context that trusts exactly ``cert_pem``."""
    context = ssl.create_default_context(ssl.Purpose.SERVER_AUTH)
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "upstream.pem"
        path.write_bytes(cert_pem)
        context.load_verify_locations(cafile=str(path))
    return context


@dataclass
class GateCounts:
    """Handshakes admitted and refused since start, and the last refusal."""

    admitted: int = 0
    refused: int = 0
    last_refusal: str = ""
    by_subprotocol: dict[str, int] = field(default_factory=dict)


class Gate:
    """Listen on ``host:port``, admit by :class:`Admission`, relay to ``wss://host:upstream_port``.

    Parameters
    ----------
    host, port : str, int
        Where clients connect (0: any free port; :attr:`port` is the one bound).
    upstream_port : int
        The SDK server's TLS port on ``host``.
    upstream_ssl : ssl.SSLContext
        Trusts the SDK server's certificate (:func:`trusting`).
    admission : Admission
        Who may connect.
    """

    def __init__(
        self, host: str, port: int, upstream_port: int, upstream_ssl: ssl.SSLContext, admission: Admission
    ) -> None:
        self.host, self.requested_port = host, int(port)
        self.upstream = f"wss://{host}:{int(upstream_port)}"
        self.upstream_ssl = upstream_ssl
        self.admission = admission
        self.counts = GateCounts()
        self.port = 0
        self._loop = asyncio.new_event_loop()
        self._thread = threading.Thread(target=self._loop.run_forever, name="foxglove-gate", daemon=True)
        self._server = None

    def start(self) -> int:
        """Bind and serve in a thread of its own; the port bound. Raises OSError (busy port)."""

        async def open_server():
            return await serve(
                self._relay,
                self.host,
                self.requested_port,
                subprotocols=list(SUBPROTOCOLS),
                process_request=self._admit,
                compression=None,
                max_size=None,
                logger=_QUIET,
            )

        self._thread.start()
        try:
            self._server = asyncio.run_coroutine_threadsafe(open_server(), self._loop).result(10.0)
        except BaseException:
            self._loop.call_soon_threadsafe(self._loop.stop)
            raise
        self.port = int(next(iter(self._server.sockets)).getsockname()[1])
        return self.port

    def stop(self) -> None:
        """Close every relayed connection and the listening socket."""
        if self._server is not None:

            async def close():
                self._server.close()
                await self._server.wait_closed()

            try:
                asyncio.run_coroutine_threadsafe(close(), self._loop).result(5.0)
            except Exception:  # stopping: what is left closes with the process
                pass
        self._loop.call_soon_threadsafe(self._loop.stop)
        self._thread.join(timeout=5.0)

    def _admit(self, connection, request):
        reason = self.admission.refusal(request.headers.get("Origin"), request.path)
        if reason is None:
            return None
        self.counts.refused += 1
        self.counts.last_refusal = reason
        return connection.respond(HTTPStatus.FORBIDDEN, reason + "\n")

    async def _relay(self, client) -> None:
        self.counts.admitted += 1
        offered = client.subprotocol or ""
        self.counts.by_subprotocol[offered] = self.counts.by_subprotocol.get(offered, 0) + 1
        try:
            async with connect(
                self.upstream,
                ssl=self.upstream_ssl,
                subprotocols=[UPSTREAM_SUBPROTOCOL],
                compression=None,
                max_size=None,
                open_timeout=UPSTREAM_TIMEOUT_S,
            ) as server:
                await _pump_both(client, server)
        except OSError:
            await client.close(1011, "live view unavailable")


async def _pump_both(a, b) -> None:
    """Copy frames both ways (text stays text, binary stays binary) until one side closes."""

    async def pump(source, sink) -> None:
        try:
            async for frame in source:
                await sink.send(frame)
        except ConnectionClosed:
            pass
        finally:
            await sink.close()

    await asyncio.gather(pump(a, b), pump(b, a))
