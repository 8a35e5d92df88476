"""The viewer's one server: the page's static files over HTTP and live points over a websocket,
on one port (websockets' own request hook serves the files; no second web framework). Binds the
port; only this module and the hub (:mod:`.hub`, which writes to the pages) touch sockets.

Every request passes the checks of :mod:`.checks` (127.0.0.1 by default, only GET, the Host,
the Origin and the token on every path, an allow-list of the page's files) before anything is
served; each page's socket is then the hub's (:meth:`.hub.ViewerHub.handler`). A request
refused there (a wrong or missing token, a foreign Origin) is counted by reason; the first of
each reason is said on stderr at once, and the counts when the viewer closes.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable, Iterable
from urllib.parse import quote

from mocap_stream.adapters.addresses import DEFAULT_HOST
from mocap_stream.live.lifecycle import warn as warn_stderr
from mocap_stream.viewer import protocol
from mocap_stream.viewer.checks import (
    SECURITY_HEADERS,
    Gate,
    answer,
    static_files,
    url_host,
)
from mocap_stream.viewer.hub import SEND_BUFFER_BYTES, ViewerHub
from websockets.asyncio.server import Server, ServerConnection, serve
from websockets.datastructures import Headers
from websockets.http11 import Request, Response

DEFAULT_PORT = 8765


def _file_response(body: bytes, content_type: str) -> Response:
    headers = Headers(
        [("Content-Type", content_type), ("Content-Length", str(len(body))), *SECURITY_HEADERS]
    )
    return Response(200, "OK", headers, body)


class ViewerServer:
    """A bound viewer: ``url`` is the page's address (with the token, if any); ``refused``
    counts the requests refused so far, by reason."""

    def __init__(
        self,
        hub: ViewerHub,
        gate: Gate,
        server: Server,
        refused: Counter[str],
        warn: Callable[[str], None],
    ) -> None:
        self.hub, self.gate, self.server = hub, gate, server
        self.refused, self.warn = refused, warn
        wildcard = {"0.0.0.0": "127.0.0.1", "::": "[::1]", "": "127.0.0.1"}  # ``::``: IPv6 only
        shown = wildcard.get(gate.host) or url_host(gate.host)
        query = f"?token={quote(gate.token, safe='')}" if gate.token else ""
        self.url = f"http://{shown}:{gate.port}/{query}"

    @property
    def port(self) -> int:
        return self.gate.port

    async def close(self) -> None:
        self.server.close(close_connections=False)
        await self.hub.close()
        await self.server.wait_closed()
        if self.refused:
            counts = ", ".join(f"{n} {reason}" for reason, n in sorted(self.refused.items()))
            self.warn(f"mocap-stream: viewer: refused {self.refused.total()} requests: {counts}")


async def start_viewer(
    hub: ViewerHub,
    *,
    host: str = DEFAULT_HOST,
    port: int = DEFAULT_PORT,
    token: str | None = None,
    allow_origins: Iterable[str] = (),
    warn: Callable[[str], None] = warn_stderr,
) -> ViewerServer:
    """Bind ``host``:``port`` (0 picks a free port) and serve the page and the socket;
    ``warn`` is told of refused requests.

    Raises
    ------
    OSError
        When the port cannot be bound; the message names host and port.
    """
    served = static_files(token)
    gates: list[Gate] = []
    refused: Counter[str] = Counter()

    def process_request(connection: ServerConnection, request: Request) -> Response | None:
        verdict = answer(
            gates[0], served, request.method, request.path, request.headers.raw_items()
        )
        if verdict.status == 101:
            return None
        if verdict.status == 200:
            return _file_response(verdict.body, verdict.content_type)
        if verdict.status in (403, 405):  # refused by the gate (a 404 is only a wrong path)
            _count_refusal(refused, verdict.reason, connection, warn)
        return connection.respond(verdict.status, verdict.reason + "\n")

    try:
        server = await serve(
            hub.handler, host, port, process_request=process_request,
            max_size=protocol.MAX_CONTROL_BYTES, compression=None,
            write_limit=SEND_BUFFER_BYTES, max_queue=16, close_timeout=2.0,
        )  # fmt: skip
    except OSError as exc:
        raise OSError(
            exc.errno, f"cannot serve the viewer on {host}:{port}: {exc.strerror}"
        ) from exc
    bound = server.sockets[0].getsockname()[1]
    gates.append(Gate(host, bound, token, frozenset(allow_origins)))
    return ViewerServer(hub, gates[0], server, refused, warn)


def _count_refusal(
    refused: Counter[str], reason: str, connection: ServerConnection, warn: Callable[[str], None]
) -> None:
    """Count a refused request; say the first of its reason, with who sent it."""
    reason = reason.removeprefix("Forbidden: ").removeprefix("Method Not Allowed: ")
    refused[reason] += 1
    if refused[reason] == 1:
        peer = connection.remote_address
        who = f"{url_host(str(peer[0]))}:{peer[1]}" if peer else "a peer"
        warn(f"mocap-stream: viewer: refused a request from {who}: {reason} (more are counted)")
