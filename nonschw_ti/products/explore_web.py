"""``nonschw-ti explore RUN --web``: select a cell of a map in rerun's viewer, see its orbit.

The page is rerun's notebook widget (the ``rerun-notebook`` package: the viewer compiled to
WebAssembly) run in a plain web page served from here, with a small stand-in for the notebook's
model: what the widget sends (the viewer's events) is posted back to this process, and what this
process sends (recording data) is fetched by the page. A selection on the map names the cell;
the cell is integrated in the thread that runs Taichi (this one: ``serve``) while the page shows
"integrating ...", and its section and histories go to the viewer as more of the same recording
(``explore.log_cells``). Everything lives in this process: Ctrl-C, or the end of the command,
leaves nothing running.
"""
from __future__ import annotations

import http.server
import queue
import threading


from ..errors import NonschwError, install_hint
from .explore import Explorer, selected_cell

#: How long a page's request for more data waits before it asks again (seconds).
POLL_S = 15.0

PAGE = """<!doctype html>
<html><head><meta charset="utf-8"><title>nonschw-ti explore: {name}</title>
<link rel="stylesheet" href="/widget.css">
<style>html, body {{ margin: 0; height: 100%; overflow: hidden; }} #viewer {{ width: 100%; height: 100%; }}</style>
</head><body><div id="viewer" class="rerun_notebook"></div>
<script type="module">
import widget from "/widget.js";
const listeners = {{}};
const state = {{_width: "auto", _height: "auto", _url: null, _panel_states: {{}}, _fallback_token: null, _theme: "light"}};
const model = {{
  get: (key) => state[key],
  set: (key, value) => {{ state[key] = value; }},
  save_changes: () => {{}},
  on: (name, callback) => {{ (listeners[name] = listeners[name] || []).push(callback); }},
  off: () => {{}},
  send: (message) => {{
    if (message === "ready") {{ ready(); return; }}
    fetch("/event", {{method: "POST", body: typeof message === "string" ? message : JSON.stringify(message)}});
  }},
}};
let next = 0;
async function ready() {{
  for (;;) {{
    let response;
    try {{ response = await fetch(`/data?after=${{next}}`); }} catch (e) {{ await new Promise(r => setTimeout(r, 1000)); continue; }}
    if (response.status === 410) return;  // the command has ended
    if (response.status !== 200) continue;
    next = Number(response.headers.get("x-next"));
    const bytes = await response.arrayBuffer();
    for (const callback of listeners["msg:custom"] || []) callback({{type: "rrd"}}, [new DataView(bytes)]);
  }}
}}
widget.render({{model, el: document.getElementById("viewer")}});
</script></body></html>
"""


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
        handler = _handler(self)
        try:
            self.httpd = http.server.ThreadingHTTPServer((bind, port), handler)
        except OSError as exc:
            raise NonschwError(f"--port {port} on {bind}: {exc.strerror or exc}") from None
        self.httpd.daemon_threads = True
        self.port = self.httpd.server_address[1]

    @property
    def url(self) -> str:
        host = "localhost" if self.bind in ("127.0.0.1", "0.0.0.0") else self.bind
        return f"http://{host}:{self.port}/"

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


def _handler(server: ExploreServer):
    class Handler(http.server.BaseHTTPRequestHandler):
        def log_message(self, *args):  # (quiet: the command prints what matters)
            pass

        def _send(self, code: int, body: bytes = b"", kind: str = "text/plain", headers: dict | None = None):
            try:
                self._reply(code, body, kind, headers)
            except (BrokenPipeError, ConnectionResetError):  # (the page went away: nothing to tell it)
                pass

        def _reply(self, code, body, kind, headers):
            self.send_response(code)
            self.send_header("Content-Type", kind)
            self.send_header("Content-Length", str(len(body)))
            self.send_header("Cache-Control", "no-store")
            for k, v in (headers or {}).items():
                self.send_header(k, v)
            self.end_headers()
            self.wfile.write(body)

        def do_GET(self):
            path = self.path.split("?")[0]
            if path == "/":
                return self._send(200, PAGE.format(name=server.explorer.ds.name).encode(), "text/html; charset=utf-8")
            if path in ("/widget.js", "/widget.css", "/re_viewer_bg.wasm"):
                kind = {"js": "text/javascript", "css": "text/css", "wasm": "application/wasm"}[path.rsplit(".", 1)[1]]
                return self._send(200, (server.static / path[1:]).read_bytes(), kind)
            if path == "/data":
                return self._data()
            return self._send(404, b"not found")

        def _data(self):
            try:
                after = int(self.path.split("after=", 1)[1]) if "after=" in self.path else 0
            except ValueError:
                return self._send(400, b"bad after")
            with server.changed:
                server.changed.wait_for(lambda: server.closed or len(server.data) > after, timeout=POLL_S)
                if server.closed:
                    return self._send(410, b"ended")
                if len(server.data) <= after:
                    return self._send(204)
                image = server.data[after]
            return self._send(200, image, "application/octet-stream", {"x-next": str(after + 1)})

        def do_POST(self):
            if self.path != "/event":
                return self._send(404, b"not found")
            size = int(self.headers.get("Content-Length") or 0)
            if size > 1_000_000:
                return self._send(413, b"too large")
            server.events.put(self.rfile.read(size).decode("utf-8", "replace"))
            return self._send(204)

    return Handler


def serve_explorer(explorer: Explorer, *, port: int, bind: str, out=print) -> int:
    """The command's ``--web``: print the address, serve until Ctrl-C (exit code 130)."""
    server = ExploreServer(explorer, port=port, bind=bind, log=lambda text: out(text, flush=True))
    out(f"exploring {explorer.ds.path} in rerun's web viewer (Ctrl-C stops it); open", flush=True)
    out(f"  {server.url}", flush=True)
    out(server.remote_hint(), flush=True)
    try:
        server.serve()
    except KeyboardInterrupt:
        return 130
    return 0

