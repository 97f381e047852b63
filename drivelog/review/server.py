"""The HTTP server of `drivelog review`: the API (`drivelog.review.api`) and the static page.

Built on the standard library's threading HTTP server: a local, single-user tool bound to
127.0.0.1 by default, with nothing to install (the project's dependency list is fixed; a web
framework would add one for routing a dozen paths). What a framework would otherwise give, here:
one thread per connection (a slow frame read never stalls the page), a bounded request body
(`MAX_BODY_BYTES`; a bad or short Content-Length is a 400), a socket timeout per connection
(`REQUEST_TIMEOUT_S`), every failure answered as one JSON line (an unexpected one as a 500 that
names the path, never a dropped connection), and Ctrl-C closing the socket and the open drive
logs. ``/`` is ``static/index.html``; ``/static/NAME`` is a file of the package's ``static/``
folder (resolved inside it, nothing else is served); ``/api/...`` is the API, which reads only
files the dataset names.
"""

from __future__ import annotations

import contextlib
import mimetypes
import threading
from dataclasses import dataclass
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar
from urllib.parse import unquote

from drivelog.errors import DrivelogError
from drivelog.io.paths import UnsafePathError, resolve_inside
from drivelog.review.api import MAX_BODY_BYTES, ApiError, Response, ReviewApi, json_response

if TYPE_CHECKING:
    from collections.abc import Callable

STATIC_DIR = Path(__file__).with_name("static")
DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8765
REQUEST_TIMEOUT_S = 60.0


class ReviewError(DrivelogError):
    """`drivelog review` could not start (no dataset, a port in use)."""


@dataclass(frozen=True, slots=True)
class ReviewConfig:
    """Where `drivelog review` listens (``--host``, ``--port``; port 0 picks a free one)."""

    host: str = DEFAULT_HOST
    port: int = DEFAULT_PORT
    eval_dir: Path | None = None  # an eval folder to show the repeat runs' p over time


def static_response(name: str) -> Response:
    try:
        path = resolve_inside(STATIC_DIR, name, what="static file")
    except UnsafePathError as err:
        return json_response({"error": str(err)}, 404)
    if not path.is_file():
        return json_response({"error": f"no static file {name!r}"}, 404)
    kind = mimetypes.guess_type(path.name)[0] or "application/octet-stream"
    if kind.startswith("text/") or kind == "application/javascript":
        kind += "; charset=utf-8"
    return Response(200, kind, path.read_bytes(), (("Cache-Control", "no-cache"),))


class _Handler(BaseHTTPRequestHandler):
    api: ClassVar[ReviewApi]
    server_version = "drivelog-review"
    protocol_version = "HTTP/1.1"
    timeout = REQUEST_TIMEOUT_S  # a client that stops sending mid-request frees its thread

    def log_message(self, format: str, *args: Any) -> None:  # noqa: A002 - the base's name
        """Quiet: one line per request would bury the address line."""

    def _send(self, response: Response) -> None:
        self.send_response(response.status)
        self.send_header("Content-Type", response.content_type)
        self.send_header("Content-Length", str(len(response.body)))
        self.send_header("X-Content-Type-Options", "nosniff")
        for key, value in response.headers:
            self.send_header(key, value)
        self.end_headers()
        if self.command != "HEAD":
            with contextlib.suppress(BrokenPipeError, ConnectionResetError):
                self.wfile.write(response.body)

    def _refuse(self, status: int, message: str) -> None:
        """Answer with a one-line error and drop the connection (its body is left unread)."""
        self._send(json_response({"error": message}, status))
        self.close_connection = True

    def _body(self) -> bytes | None:
        text = (self.headers.get("Content-Length") or "0").strip()
        if not text.isdigit():
            self._refuse(400, f"Content-Length {text!r} is not a byte count")
            return None
        length = int(text)
        if length > MAX_BODY_BYTES:
            self._refuse(413, f"the request body is over {MAX_BODY_BYTES >> 20} MiB")
            return None
        body = self.rfile.read(length) if length else b""
        if len(body) != length:
            self._refuse(400, f"the request body ended after {len(body)} of {length} bytes")
            return None
        return body

    def _dispatch(self) -> None:
        try:
            self._answer()
        except (BrokenPipeError, ConnectionResetError, TimeoutError):
            self.close_connection = True
        except Exception as err:  # noqa: BLE001 - one request's fault must not kill the server
            message = f"{type(err).__name__}: {' '.join(str(err).split())}"
            with contextlib.suppress(OSError):
                self._refuse(500, f"drivelog review failed on {self.path} ({message}); report it")

    def _answer(self) -> None:
        path = unquote(self.path.split("?", 1)[0])
        if path.startswith("/api/"):
            body = self._body() if self.command in {"PUT", "POST"} else b""
            if body is None:
                return
            self._send(self.api.handle(self.command, self.path, body))
        elif self.command not in {"GET", "HEAD"}:
            self._send(json_response({"error": f"{self.command} is not allowed on {path}"}, 405))
        elif path in {"/", "/index.html"}:
            self._send(static_response("index.html"))
        elif path.startswith("/static/"):
            self._send(static_response(path.removeprefix("/static/")))
        else:
            self._send(json_response({"error": f"no such page {path!r}"}, 404))

    do_GET = do_HEAD = do_PUT = do_POST = do_DELETE = _dispatch  # noqa: N815 - the base's names


def make_server(dataset: Path, config: ReviewConfig) -> ThreadingHTTPServer:
    """A server for ``dataset`` bound to ``config``'s address (not yet serving)."""
    try:
        api = ReviewApi(Path(dataset), eval_dir=config.eval_dir)
    except ApiError as err:
        raise ReviewError(str(err)) from err
    handler = type("ReviewHandler", (_Handler,), {"api": api})
    try:
        server = ThreadingHTTPServer((config.host, config.port), handler)
    except OSError as err:
        raise ReviewError(
            f"cannot listen on {config.host}:{config.port} ({err.strerror}); "
            "pass another --port (0 picks a free one)"
        ) from err
    server.daemon_threads = True
    return server


def server_url(server: ThreadingHTTPServer) -> str:
    host, port = server.server_address[:2]
    text = host.decode() if isinstance(host, bytes) else str(host)
    shown = f"[{text}]" if ":" in text else text
    return f"http://{shown}:{port}/"


def serve_review(
    dataset: Path, config: ReviewConfig, *, on_ready: Callable[[str], None] = print
) -> None:
    """Serve ``dataset`` until Ctrl-C (then close cleanly and return)."""
    server = make_server(dataset, config)
    on_ready(server_url(server))
    try:
        server.serve_forever()
    except KeyboardInterrupt:
        pass
    finally:
        server.server_close()
        _close_api(server)


def _close_api(server: ThreadingHTTPServer) -> None:
    api = getattr(server.RequestHandlerClass, "api", None)
    if isinstance(api, ReviewApi):
        api.close()


def start_in_thread(dataset: Path, config: ReviewConfig) -> tuple[ThreadingHTTPServer, str]:
    """Start serving in a background thread (tests); stop with ``server.shutdown()``."""
    server = make_server(dataset, config)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    return server, server_url(server)
