"""``nonschw-ti explore RUN --web``: select a cell of a map in rerun's viewer, see its orbit.

The page is rerun's notebook widget (the ``rerun-notebook`` package: the viewer compiled to
WebAssembly) run in a plain web page served from here, with a small stand-in for the notebook's
model: what the widget sends (the viewer's events) is posted back to this process, and what this
process sends (recording data) is fetched by the page. A selection on the map names the cell;
the cell is integrated in the thread that runs Taichi (this one: ``serve``) while the page shows
"integrating ...", and its section and histories go to the viewer as more of the same recording
(``explore.log_cells``). Everything lives in this process: Ctrl-C, or the end of the command,
leaves nothing running.

Another site open in the same browser must neither read the map nor send selections: a request
is served only with a ``Host`` that names this server (``allowed_hosts``: no DNS rebinding), an
``Origin``, where one is sent, of this server, and, for the data and the events, the run's
secret token (printed once, in the address: ``?token=``; the page reads it from its own address
and sends it as ``X-Token``). The page shell and the widget's files are served without the token:
they hold nothing of the run but its name (escaped), and a module script's imports carry no
header. The page runs only this server's scripts (Content-Security-Policy); a malformed request
is answered 4xx, never a traceback.
"""
from __future__ import annotations

import hmac
import html
import http.server
import queue
import re
import secrets
import socket
import sys
import threading
import urllib.parse

from ..errors import NonschwError, install_hint
from .explore import Explorer, selected_cell
from .web import CheckedHandler, allowed_hosts, stopped_by_signals

#: How long a page's request for more data waits before it asks again (seconds).
POLL_S = 15.0

#: The page shell: no script or style of its own inline (the Content-Security-Policy allows only
#: this server's files), and the journal's name, the one stored text in it, escaped.
PAGE = """<!doctype html>
<html><head><meta charset="utf-8"><title>nonschw-ti explore: {name}</title>
<link rel="stylesheet" href="/widget.css"><link rel="stylesheet" href="/page.css">
</head><body><div id="viewer" class="rerun_notebook"></div>
<script type="module" src="/page.js"></script></body></html>
"""

PAGE_CSS = "html, body { margin: 0; height: 100%; overflow: hidden; } #viewer { width: 100%; height: 100%; }\n"

#: The notebook model's stand-in (module doc). The run's token comes from the page's own address
#: (``?token=``, as the command prints it) and goes with every request for data or with events.
PAGE_JS = """import widget from "/widget.js";
const token = new URLSearchParams(location.search).get("token") || "";
const viewer = document.getElementById("viewer");
function refuse(text) { viewer.textContent = text; }
const listeners = {};
const state = {_width: "auto", _height: "auto", _url: null, _panel_states: {}, _fallback_token: null, _theme: "light"};
const model = {
  get: (key) => state[key],
  set: (key, value) => { state[key] = value; },
  save_changes: () => {},
  on: (name, callback) => { (listeners[name] = listeners[name] || []).push(callback); },
  off: () => {},
  send: (message) => {
    if (message === "ready") { ready(); return; }
    fetch("/event", {method: "POST", headers: {"X-Token": token},
                     body: typeof message === "string" ? message : JSON.stringify(message)});
  },
};
const pause = (ms) => new Promise(r => setTimeout(r, ms));
let next = 0;
async function ready() {
  for (;;) {
    let response;
    try { response = await fetch(`/data?after=${next}`, {headers: {"X-Token": token}}); }
    catch (e) { await pause(1000); continue; }
    if (response.status === 410) return;  // the command has ended
    if (response.status === 403) { refuse(FORBIDDEN); return; }
    if (response.status === 204) continue;  // nothing new yet: ask again
    if (response.status !== 200) { await pause(1000); continue; }
    next = Number(response.headers.get("x-next"));
    const bytes = await response.arrayBuffer();
    for (const callback of listeners["msg:custom"] || []) callback({type: "rrd"}, [new DataView(bytes)]);
  }
}
const FORBIDDEN = "open the address that nonschw-ti explore printed, with its ?token=";
if (token) widget.render({model, el: viewer}); else refuse(FORBIDDEN);
"""

#: No markup or script but this server's own files; no framing; the browser keeps to the types sent.
HEADERS = {
    "Content-Security-Policy": "default-src 'none'; script-src 'self' 'wasm-unsafe-eval'; style-src 'self'; "
                               "connect-src 'self'; img-src 'self' data: blob:; worker-src 'self' blob:; "
                               "font-src 'self' data:; base-uri 'none'; form-action 'none'; frame-ancestors 'none'",
    "X-Content-Type-Options": "nosniff",
    "Referrer-Policy": "no-referrer",
    "Cache-Control": "no-store",
}
#: The largest event the page posts (a viewer's selection is well under a kilobyte).
MAX_EVENT = 1_000_000

def _assets():
    try:
        import rerun_notebook
    except ImportError:
        raise NonschwError(f"explore --web needs rerun's notebook widget: {install_hint('explore')}") from None
    return rerun_notebook.STATIC_DIR


class ExploreServer:
    """The page, the viewer's assets and the two channels (module doc) on ``bind``:``port``."""

    def __init__(self, explorer: Explorer, *, port: int = 9090, bind: str = "127.0.0.1", log=None):
        self.explorer, self.port, self.bind = explorer, port, bind
        self.static = _assets()
        self.events: queue.Queue = queue.Queue()
        self.data: list[bytes] = []
        self.changed = threading.Condition()
        self.closed = False
        self.log = log or (lambda text: None)
        self.token = secrets.token_urlsafe(24)  # (the run's secret: module doc)
        try:
            self.httpd = _Server((bind, port), _handler(self))
        except OSError as exc:
            raise NonschwError(f"--port {port} on {bind}: {exc.strerror or exc}") from None
        self.port = self.httpd.server_address[1]
        self.hosts = allowed_hosts(bind, self.port)

    @property
    def url(self) -> str:
        """The page's address with the run's token (what the command prints, once)."""
        host = "localhost" if self.bind in ("127.0.0.1", "0.0.0.0", "::1", "::") else self.bind
        host = f"[{host}]" if ":" in host else host
        return f"http://{host}:{self.port}/?token={self.token}"

    def remote_hint(self) -> str:
        if self.bind in ("127.0.0.1", "localhost"):
            return f"from another machine, forward the port first: ssh -L {self.port}:localhost:{self.port} THIS_HOST"
        return "from another machine, open the same address with this machine's name"

    def push(self, image: bytes) -> None:
        with self.changed:
            self.data.append(image)
            self.changed.notify_all()

    def _update(self, fresh=(), status: str = "") -> None:
        from .recording import stream_image

        self.push(stream_image(self.explorer.ds, lambda rec: self.explorer.log(rec, fresh, status)))
        if status:
            self.log(status)

    def serve(self, until=None) -> None:
        """Serve until Ctrl-C (or ``until()`` is true): integrate each selected cell in this
        thread and send it to the page."""
        thread = threading.Thread(target=self.httpd.serve_forever, name="explore-http", daemon=True)
        thread.start()
        try:
            self._update(status="select a cell of the map to integrate its orbit")
            while until is None or not until():
                try:
                    event = self.events.get(timeout=0.2)
                except queue.Empty:
                    continue
                cell = self.cell_of(event)
                if cell is not None:
                    self.explore(cell)
        finally:
            self.close()

    def explore(self, cell: int) -> None:
        self.explorer.select(cell, self._update)

    def cell_of(self, event: str) -> int | None:
        """The map cell a viewer event (its JSON) selects, or None."""
        from rerun._event import _viewer_event_from_json_str

        try:
            parsed = _viewer_event_from_json_str(event)
        except (ValueError, KeyError, TypeError):
            return None
        return selected_cell(self.explorer.ds, parsed)

    def close(self) -> None:
        with self.changed:
            self.closed = True
            self.changed.notify_all()
        self.httpd.shutdown()
        self.httpd.server_close()


class _Server(http.server.ThreadingHTTPServer):
    daemon_threads = True

    def __init__(self, address, handler):
        self.address_family = socket.AF_INET6 if ":" in address[0] else socket.AF_INET
        super().__init__(address, handler)

    def handle_error(self, request, client_address):
        """One line, never a traceback (a request the handler did not foresee)."""
        exc = sys.exc_info()[1]
        if not isinstance(exc, OSError):  # (a connection gone: nothing to say)
            sys.stderr.write(f"explore --web: a request from {client_address[0]} failed: "
                             f"{type(exc).__name__}: {exc}\n")


class _Handler(CheckedHandler):
    """The requests of one ``ExploreServer`` (``app``, set by ``_handler``): checked, then served."""

    def __getattr__(self, name):
        if name.startswith("do_"):  # (any other method: 405, not the standard 501)
            return lambda: self._send(405, b"method not allowed", headers={"Allow": "GET, POST"})
        raise AttributeError(name)

    def _send(self, code: int, body: bytes = b"", kind: str = "text/plain", headers: dict | None = None):
        try:
            self._reply(code, body, kind, headers)
        except OSError:  # (the page went away: nothing to tell it)
            self.close_connection = True

    def _reply(self, code, body, kind, headers):
        self.send_response(code)
        self.send_header("Content-Type", kind)
        self.send_header("Content-Length", str(len(body)))
        for k, v in {**HEADERS, **(headers or {})}.items():
            self.send_header(k, v)
        self.end_headers()
        if self.command != "HEAD":
            self.wfile.write(body)

    def _host_ok(self) -> bool:
        """The ``Host`` header names this server (``allowed_hosts``), or is the address the
        request came in on, with the port (an address typed in is no rebinding)."""
        host = (self.headers.get("Host") or "").strip().lower()
        if host in self.app.hosts:
            return True
        local = self.connection.getsockname()[0]
        return host in (f"{local}:{self.app.port}", f"[{local}]:{self.app.port}")

    def _origin_ok(self) -> bool:
        """No ``Origin`` (not a browser's cross-site request), or this server's own."""
        origin = self.headers.get("Origin")
        return origin is None or origin.strip().lower() == f"http://{(self.headers.get('Host') or '').lower()}"

    def _token_ok(self) -> bool:
        given = (self.headers.get("X-Token") or "").encode("utf-8", "replace")
        return hmac.compare_digest(given, self.app.token.encode())

    def _route(self):
        """(path, query) of the request, or None after a 4xx answer."""
        try:
            parts = urllib.parse.urlsplit(self.path)
            query = urllib.parse.parse_qs(parts.query, errors="strict", max_num_fields=8)
            path = urllib.parse.unquote(parts.path, errors="strict")
        except (ValueError, UnicodeError):
            return self._send(400, b"bad request")
        if not self.path.startswith("/") or parts.netloc:
            return self._send(400, b"bad request")
        if not self._host_ok():
            return self._send(403, b"unknown Host")
        if not self._origin_ok():
            return self._send(403, b"cross-origin request")
        if path in ("/data", "/event") and not self._token_ok():
            return self._send(403, b"no or wrong token: open the address the command printed")
        return path, query

    def do_HEAD(self):
        self.do_GET()

    def do_GET(self):
        route = self._route()
        if route is None:
            return
        path, query = route
        if path == "/":
            return self._send(200, PAGE.format(name=html.escape(self.app.explorer.ds.name)).encode(),
                              "text/html; charset=utf-8")
        if path == "/page.js":
            return self._send(200, PAGE_JS.encode(), "text/javascript; charset=utf-8")
        if path == "/page.css":
            return self._send(200, PAGE_CSS.encode(), "text/css; charset=utf-8")
        if path in ("/widget.js", "/widget.css", "/re_viewer_bg.wasm"):
            kind = {"js": "text/javascript", "css": "text/css", "wasm": "application/wasm"}[path.rsplit(".", 1)[1]]
            return self._send(200, (self.app.static / path[1:]).read_bytes(), kind)
        if path == "/data":
            return self._data(query)
        if path == "/event":
            return self._send(405, b"method not allowed", headers={"Allow": "POST"})
        return self._send(404, b"not found")

    def _data(self, query):
        """The image after the ``after`` the page holds (0 to the count sent: the page never
        asks further ahead), long-polled."""
        after = query.get("after", ["0"])
        if len(after) != 1 or not re.fullmatch(r"[0-9]{1,9}", after[0]):
            return self._send(400, b"bad after")
        after = int(after[0])
        with self.app.changed:
            if after > len(self.app.data):
                return self._send(400, b"bad after")
            self.app.changed.wait_for(lambda: self.app.closed or len(self.app.data) > after, timeout=POLL_S)
            if self.app.closed:
                return self._send(410, b"ended")
            if len(self.app.data) <= after:
                return self._send(204)
            image = self.app.data[after]
        return self._send(200, image, "application/octet-stream", {"x-next": str(after + 1)})

    def do_POST(self):
        route = self._route()
        if route is None:
            return
        if route[0] != "/event":
            return self._send(404 if route[0] not in ("/", "/data") else 405, b"not found")
        self.close_connection = True  # (a body left unread must not be taken for the next request)
        if "Transfer-Encoding" in self.headers:
            return self._send(411, b"give the Content-Length")
        size = (self.headers.get("Content-Length") or "").strip()
        if not size:
            return self._send(411, b"give the Content-Length")
        if not re.fullmatch(r"[0-9]{1,12}", size):
            return self._send(400, b"bad Content-Length")
        if int(size) > MAX_EVENT:
            return self._send(413, b"too large")
        try:
            body = self.rfile.read(int(size))
        except OSError:  # (a sender that stopped: nothing to answer)
            return
        if len(body) != int(size):
            return self._send(400, b"body shorter than its Content-Length")
        self.app.events.put(body.decode("utf-8", "replace"))
        return self._send(204)


def _handler(server: ExploreServer):
    return type("Handler", (_Handler,), {"app": server})


def serve_explorer(explorer: Explorer, *, port: int, bind: str, out=print) -> int:
    """The command's ``--web``: print the address (with the run's token), serve until Ctrl-C or
    SIGTERM (exit code 130). Both signals are handled here, even where the process was started
    with SIGINT ignored (a background job of a script), as ``view --web`` does."""
    server = ExploreServer(explorer, port=port, bind=bind, log=lambda text: out(text, flush=True))
    try:
        with stopped_by_signals():
            out(f"exploring {explorer.ds.path} in rerun's web viewer (Ctrl-C stops it); open", flush=True)
            out(f"  {server.url}", flush=True)
            out(server.remote_hint(), flush=True)
            server.serve()
    except KeyboardInterrupt:
        server.httpd.server_close()  # (closed already where serve() ran; else its socket only)
        return 130
    return 0
