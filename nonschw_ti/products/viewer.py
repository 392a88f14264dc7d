"""Serving recordings in rerun's web viewer (``nonschw-ti view --web``, the browser test): the
rerun program as a child process that dies with its parent, behind a small server of ours.

rerun's own servers (the page and its files; its gRPC-web relay, which serves whatever it holds to
anyone and also takes writes, ``WriteMessages``) check neither a token nor the ``Host``; so rerun
gets no recording at all: it is started without files (``rerun --serve-web`` with no paths, on two
private ports of 127.0.0.1), serves only the viewer's page and files (public anyway), and its relay
holds nothing of ours. What the user reaches is ``ViewerProxy`` on ``--bind``:``port``. It serves a
request only with a ``Host`` that names this machine (``web.allowed_hosts``), an ``Origin``, where
one is sent, of the page (``http://HOST:port``), and the run's secret token as the first segment of
the path (``/TOKEN/...``, printed once in the address); then it serves each recording's bytes
itself, at ``/TOKEN/recordings/NAME.rrd`` (the page's own origin), rerun's page with one script
of ours (``PAGE_JS``), and passes every other request (read only: GET and HEAD, without a body) on
to rerun's page server without the token. The printed address names the recordings (``?url=...``,
one per recording); the script fetches them and hands their bytes to the viewer as a stream, which
it follows to the latest data (a ``url=`` it opened itself would be a file, played from the start).
The page takes the token along by itself for its own files (relative addresses). A malformed
request is answered 4xx, never a traceback. rerun's own ports stay open to
the users of this machine (nothing keeps them out of a loopback port), but there they find an
empty viewer, never the recordings; docs/replay.md#view-web has the rest.
"""
from __future__ import annotations

import errno
import hmac
import http.client
import http.server
import ipaddress
import os
import pathlib
import re
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
import urllib.parse

from .._children import child_env, die_with_parent
from ..errors import NonschwError
from .web import CheckedHandler, allowed_hosts, interrupt



def rerun_program() -> str:
    """The ``rerun`` program: the viewer binary of rerun-sdk's ``rerun_cli`` package where it is
    there (the ``rerun`` launcher script would start it as a grandchild, out of reach of our
    parent-death signal), else ``rerun`` on the PATH or beside this Python."""
    try:
        import rerun_cli

        binary = pathlib.Path(rerun_cli.__file__).with_name("rerun")
        if binary.is_file() and os.access(binary, os.X_OK) and "RERUN_CLI_PATH" not in os.environ:
            return str(binary)
    except ImportError:
        pass
    found = shutil.which("rerun") or shutil.which("rerun", path=str(pathlib.Path(sys.executable).parent))
    if not found:
        raise NonschwError("the rerun program (rerun-sdk's command line) is neither on the PATH nor beside "
                           f"{sys.executable}")
    return found


def resolve_bind(host: str) -> str:
    """The numeric address ``--bind`` names (rerun wants one: "localhost" becomes 127.0.0.1), or a
    one-line ``NonschwError`` for a name that resolves to nothing."""
    if host == "localhost":
        return "127.0.0.1"
    try:
        return socket.getaddrinfo(host, None, type=socket.SOCK_STREAM)[0][4][0]
    except (socket.gaierror, UnicodeError, IndexError):
        raise NonschwError(f"--bind {host!r} is not an address of this machine") from None


def _family(host: str):
    return socket.AF_INET6 if ":" in host else socket.AF_INET


def _port_free(host: str, port: int) -> bool:
    """Whether ``port`` can be bound on ``host``; an address this machine does not have is one
    line, not "port in use"."""
    with socket.socket(_family(host)) as s:
        try:
            s.bind((host, port))
        except OSError as exc:
            if exc.errno == errno.EADDRNOTAVAIL:
                raise NonschwError(f"--bind {host}: this machine has no such address") from None
            return False
    return True


def _listening(port: int, host: str = "127.0.0.1") -> bool:
    """Whether something accepts connections on ``port``, asked where it was bound (the wildcard
    addresses are asked on the loopback of their family)."""
    target = {"0.0.0.0": "127.0.0.1", "::": "::1"}.get(host, host)
    with socket.socket(_family(target)) as s:
        s.settimeout(0.5)
        return s.connect_ex((target, port)) == 0


#: Sent with every answer: the browser keeps to the types sent, no other site frames the viewer.
HEADERS = {"X-Content-Type-Options": "nosniff", "Content-Security-Policy": "frame-ancestors 'none'"}
#: Request headers that concern one connection only (not forwarded, either way).
HOP = {"connection", "keep-alive", "proxy-connection", "te", "trailer", "transfer-encoding", "upgrade",
       "proxy-authorization", "proxy-authenticate", "expect"}
#: The methods served (the page, its files and the recordings are only read).
METHODS = {"GET", "HEAD"}
#: Where the recordings are, under the token: ``/TOKEN/recordings/NAME.rrd``.
RECORDINGS = "/recordings/"
#: What a recording is sent as (the viewer reads the bytes, whatever the type).
RRD_TYPE = "application/octet-stream"
CHUNK = 1 << 16
#: The one script of ours in rerun's page, after the viewer's own: the page's ``url=``s that are
#: recordings of this server are fetched (same origin, the token in their path) and handed to the
#: viewer as a live stream (a channel of rerun's ``WebHandle``), not opened as files, so the
#: viewer follows the latest data as it did when rerun served them (a file it would play from the
#: start); any other ``url=`` is left to the viewer. No stored text in it.
PAGE_JS = """// nonschw-ti view --web: this server's recordings reach the viewer as a stream it follows.
(() => {
  const ours = "/" + location.pathname.split("/")[1] + "%s";
  const mine = (u) => {
    try {
      const url = new URL(u, location.href);
      return url.origin === location.origin && url.pathname.startsWith(ours);
    } catch (_) {
      return false;
    }
  };
  const Base = wasm_bindgen.WebHandle;
  wasm_bindgen.WebHandle = class extends Base {
    constructor(options) {
      const urls = [].concat(options.url || []);
      super({...options, url: urls.filter((u) => !mine(u))});
      this.recordings = urls.filter(mine);
    }
    async start(canvas) {
      await super.start(canvas);
      for (const [i, u] of this.recordings.entries()) {
        const answer = await fetch(u, {credentials: "same-origin", cache: "no-store"});
        if (!answer.ok) {
          console.error(`nonschw-ti: ${answer.status} for a recording: open the address the command printed`);
          continue;
        }
        const id = `nonschw-ti-${i}`;
        this.open_channel(id, decodeURIComponent(new URL(u, location.href).pathname.split("/").pop()));
        this.send_rrd_to_channel(id, new Uint8Array(await answer.arrayBuffer()));
      }
    }
  };
})();
""" % RECORDINGS
#: Where ``PAGE_JS`` goes in rerun's page: after the viewer's own script.
PAGE_HOOK = b'<script src="re_viewer.js"></script>'


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class _Server(http.server.ThreadingHTTPServer):
    daemon_threads = True

    def __init__(self, address, handler):
        self.address_family = _family(address[0])
        super().__init__(address, handler)

    def handle_error(self, request, client_address):
        """One line, never a traceback (a request the handler did not foresee)."""
        exc = sys.exc_info()[1]
        if not isinstance(exc, OSError):  # (a connection gone: nothing to say)
            sys.stderr.write(f"view --web: a request from {client_address[0]} failed: {type(exc).__name__}: {exc}\n")


class ViewerProxy:
    """The port the user reaches (module doc): checks each request, then serves a recording
    itself or forwards the request, without the token, to rerun's ``upstream`` page port on
    127.0.0.1 and streams the answer back."""

    def __init__(self, viewer: "WebViewer", port: int, upstream: int):
        self.viewer, self.port, self.upstream = viewer, port, upstream
        try:
            self.httpd = _Server((viewer.bind, port), _handler(self))
        except OSError as exc:
            raise NonschwError(f"port {port} on {viewer.bind}: {exc.strerror or exc}") from None
        self.thread = None

    def start(self) -> None:
        self.thread = threading.Thread(target=self.httpd.serve_forever, name=f"view-web-{self.port}", daemon=True)
        self.thread.start()

    def close(self) -> None:
        if self.thread is not None:
            self.httpd.shutdown()
        self.httpd.server_close()


class _ProxyHandler(CheckedHandler):
    """The requests to a ``ViewerProxy`` (``proxy`` and its ``viewer``, set by ``_handler``):
    checked, then served (a recording) or forwarded (the viewer's page and files)."""

    protocol_version = "HTTP/1.1"  # (the answers are streamed)

    def handle_expect_100(self):  # (no "100 Continue": no request body is taken here)
        return True

    def __getattr__(self, name):
        if name.startswith("do_"):  # (every method is checked alike; ``_forward`` says 405 for most)
            return self._forward
        raise AttributeError(name)

    def _send(self, code: int, text: str) -> None:
        body = (text + "\n").encode()
        self.close_connection = True  # (a request body left unread must not be taken for the next request)
        try:
            self.send_response(code)
            self.send_header("Content-Type", "text/plain; charset=utf-8")
            self.send_header("Content-Length", str(len(body)))
            self.send_header("Connection", "close")
            for k, v in HEADERS.items():
                self.send_header(k, v)
            self.end_headers()
            if self.command != "HEAD":
                self.wfile.write(body)
        except OSError:  # (the browser went away: nothing to tell it)
            pass

    def _host_ok(self, host: str) -> bool:
        """``Host`` names this machine (``allowed_hosts``), or is the address the request came
        in on (an address typed in is no rebinding), with this port."""
        if host in self.viewer.hosts:
            return True
        local = self.connection.getsockname()[0]
        return host in (f"{local}:{self.proxy.port}", f"[{local}]:{self.proxy.port}")

    def _origin_ok(self, host: str) -> bool:
        """No ``Origin`` (not a browser's cross-site request), or the page's: the host of this
        request, with this port."""
        origin = self.headers.get("Origin")
        return origin is None or origin.strip().lower() == f"http://{host}"

    def _path(self):
        """The path without the token, or None after a 4xx answer."""
        if not re.fullmatch(r"/[\x21-\x7e]*", self.path):  # (a path, in printable ASCII: no absolute URL)
            return self._send(400, "bad request")
        if not all(re.fullmatch(r"[\x20-\x7e\t]*", f"{k}{v}") for k, v in self.headers.items()):
            return self._send(400, "a header that is not printable ASCII")  # (nothing rerun would be sent)
        host = (self.headers.get("Host") or "").strip().lower()
        if not self._host_ok(host):
            return self._send(403, "unknown Host")
        if not self._origin_ok(host):
            return self._send(403, "cross-origin request")
        first, slash, rest = self.path[1:].partition("/")
        if not (slash and hmac.compare_digest(first.encode("utf-8", "replace"), self.viewer.token.encode())):
            return self._send(403, "no or wrong token: open the address the command printed")
        return "/" + rest

    def _no_body(self) -> bool:
        """Whether the request has no body (else a 4xx answer): the page, its files and the
        recordings are only read, so nothing here takes one, and nothing reaches rerun with one."""
        size = (self.headers.get("Content-Length") or "0").strip()
        if "Transfer-Encoding" in self.headers:
            self._send(400, "no request body here")
        elif not re.fullmatch(r"[0-9]{1,12}", size):
            self._send(400, "bad Content-Length")
        elif int(size):
            self._send(400, "no request body here")
        else:
            return True
        return False

    def _forward(self):
        path = self._path()
        if path is None:
            return
        if self.command not in METHODS:
            return self._send(405, "method not allowed")
        if not self._no_body():
            return
        if path.split("?", 1)[0] in ("/", "/index.html"):
            return self._reply(200, self.viewer.page, "text/html; charset=utf-8")
        if path == "/nonschw-ti.js":
            return self._reply(200, PAGE_JS.encode(), "text/javascript")
        if path.startswith(RECORDINGS):
            return self._recording(urllib.parse.unquote(path[len(RECORDINGS):].split("?", 1)[0]))
        headers = {k: v for k, v in self.headers.items() if k.lower() not in HOP | {"host", "content-length"}}
        headers["Host"] = f"127.0.0.1:{self.proxy.upstream}"
        upstream = http.client.HTTPConnection("127.0.0.1", self.proxy.upstream, timeout=None)
        try:
            try:
                upstream.request(self.command, path, headers=headers)
                answer = upstream.getresponse()
            except ValueError as exc:  # (a header http.client will not send: ours to refuse)
                return self._send(400, f"bad request: {exc}")
            except (OSError, http.client.HTTPException):
                return self._send(502, "rerun's web viewer does not answer")
            self._stream(answer)
        finally:
            upstream.close()

    def _reply(self, code: int, body: bytes, kind: str) -> None:
        try:
            self.send_response(code)
            self.send_header("Content-Type", kind)
            self.send_header("Content-Length", str(len(body)))
            for k, v in HEADERS.items():
                self.send_header(k, v)
            self.end_headers()
            if self.command != "HEAD":
                self.wfile.write(body)
        except OSError:
            self.close_connection = True

    def _recording(self, name: str) -> None:
        """One recording's bytes, as they are in its file, with their length."""
        path = self.viewer.recordings.get(name)
        if path is None:
            return self._send(404, "no such recording")
        try:
            f = open(path, "rb")
        except OSError as exc:
            return self._send(404, f"the recording cannot be read: {exc.strerror or exc}")
        with f:
            size = os.fstat(f.fileno()).st_size
            try:
                self.send_response(200)
                self.send_header("Content-Type", RRD_TYPE)
                self.send_header("Content-Length", str(size))
                self.send_header("Cache-Control", "no-store")
                for k, v in HEADERS.items():
                    self.send_header(k, v)
                self.end_headers()
                if self.command == "HEAD":
                    return
                left = size
                while left > 0 and (piece := f.read(min(CHUNK, left))):
                    self.wfile.write(piece)
                    left -= len(piece)
                if left:  # (the file got shorter meanwhile: the answer cannot be whole)
                    self.close_connection = True
            except OSError:  # (the browser went away)
                self.close_connection = True

    def _stream(self, answer) -> None:
        """rerun's answer, passed on as it comes: with its length where it gave one, else
        chunked (or, to an HTTP/1.0 request, until the connection closes)."""
        length = answer.getheader("Content-Length")
        bodiless = self.command == "HEAD" or answer.status in (204, 304)
        chunked = length is None and not bodiless and self.request_version == "HTTP/1.1"
        try:
            self.send_response(answer.status, answer.reason)
            for k, v in answer.getheaders():
                if k.lower() not in HOP | {"content-length", "date", "server"} | {h.lower() for h in HEADERS}:
                    self.send_header(k, v)
            for k, v in HEADERS.items():
                self.send_header(k, v)
            if length is not None:
                self.send_header("Content-Length", length)
            elif chunked:
                self.send_header("Transfer-Encoding", "chunked")
            elif not bodiless:
                self.close_connection = True
            self.end_headers()
            if bodiless:
                return
            while True:
                piece = answer.read1(CHUNK)
                if not piece:
                    break
                self.wfile.write(b"%x\r\n%s\r\n" % (len(piece), piece) if chunked else piece)
            if chunked:
                self.wfile.write(b"0\r\n\r\n")
        except (OSError, http.client.HTTPException):  # (either side went away mid-answer)
            self.close_connection = True


def _handler(proxy: ViewerProxy):
    return type("Handler", (_ProxyHandler,), {"proxy": proxy, "viewer": proxy.viewer})


def _names(paths) -> dict:
    """{NAME.rrd: path} for the recordings' addresses: each file's name, made unique (``-2``,
    ``-3``, ...) where two have the same, in characters a URL carries as they are."""
    names = {}
    for path in paths:
        stem = re.sub(r"[^A-Za-z0-9._-]", "_", path.stem) or "recording"
        name, n = f"{stem}.rrd", 1
        while name in names:
            n += 1
            name = f"{stem}-{n}.rrd"
        names[name] = path
    return names


class WebViewer:
    """rerun's web viewer showing recordings, a context manager around
    ``rerun --serve-web --web-viewer-port P --port Q --bind 127.0.0.1`` (no files; two private
    free ports) and the ``ViewerProxy`` in front of it on ``bind``:``port``, which asks for the
    run's ``token`` and serves the recordings itself; no browser is opened. Entering waits until
    rerun listens; leaving stops the proxy and rerun."""

    def __init__(self, paths, port: int = 9090, bind: str = "127.0.0.1", *, start_timeout: float = 30.0):
        if not 1 <= port <= 65535:
            raise NonschwError(f"--port {port}: choose a port from 1 to 65535")
        self.paths = [pathlib.Path(p) for p in paths]
        self.recordings = _names(self.paths)
        self.port, self.bind = port, resolve_bind(bind)
        self.start_timeout = start_timeout
        self.token = secrets.token_urlsafe(24)  # (the run's secret: module doc)
        self.private = (0, 0)  # (rerun's own ports on 127.0.0.1, chosen on entering)
        self.proc, self.proxies, self.hosts, self.page = None, [], set(), b""

    @property
    def command(self) -> list[str]:
        """rerun with no recording (module doc): a viewer's page and an empty relay."""
        return [rerun_program(), "--serve-web", "--web-viewer-port", str(self.private[0]),
                "--port", str(self.private[1]), "--bind", "127.0.0.1"]

    @property
    def host(self) -> str:
        """The host of the page's address: localhost where that reaches the viewer (127.0.0.1, ::1,
        every interface), else the one address it listens on."""
        if self.bind in ("127.0.0.1", "::1", "0.0.0.0", "::"):
            return "localhost"
        return f"[{self.bind}]" if ":" in self.bind else self.bind

    def recording_url(self, name: str) -> str:
        """Where the page reads the recording ``name`` (a key of ``recordings``), token included."""
        return f"http://{self.host}:{self.port}/{self.token}{RECORDINGS}{name}"

    @property
    def url(self) -> str:
        """The page to open, with the run's token and one ``url=`` per recording (on this
        machine, or wherever the port is forwarded to: the recordings' addresses name the same
        host and port as the page)."""
        query = "&".join("url=" + urllib.parse.quote(self.recording_url(n), safe="") for n in self.recordings)
        return f"http://{self.host}:{self.port}/{self.token}/?{query}"

    def remote_hint(self) -> str:
        """How to open the page from another machine."""
        if self.bind in ("0.0.0.0", "::"):
            return "from another machine, put this machine's name in place of localhost (everywhere in the address)"
        if not ipaddress.ip_address(self.bind).is_loopback:
            return f"from another machine, open the same address (the viewer listens on {self.bind} only)"
        target = "localhost" if self.bind == "127.0.0.1" else self.host
        return f"from another machine, forward the port first: ssh -L {self.port}:{target}:{self.port} THIS_HOST"

    def __enter__(self) -> "WebViewer":
        if not _port_free(self.bind, self.port):
            raise NonschwError(f"port {self.port} on {self.bind} is in use; choose another port with --port")
        self.hosts = allowed_hosts(self.bind, self.port)
        self._log = tempfile.TemporaryFile()
        try:
            self.private = _free_port(), _free_port()
            self.proxies = [ViewerProxy(self, self.port, self.private[0])]
            self.proc = subprocess.Popen(self.command, stdin=subprocess.DEVNULL, stdout=self._log, stderr=self._log,
                                         start_new_session=True,  # Ctrl-C reaches us, and we stop rerun
                                         preexec_fn=die_with_parent, env=child_env())  # (even when we are killed)
            deadline = time.monotonic() + self.start_timeout
            while not all(_listening(p) for p in self.private):
                if self.proc.poll() is not None or time.monotonic() > deadline:
                    raise NonschwError(f"rerun's web viewer did not start: {self._last_line()}")
                time.sleep(0.1)
            self.page = self._fetch_page()
            for proxy in self.proxies:
                proxy.start()
        except BaseException:
            self.stop()
            self._log.close()
            raise
        return self

    def _last_line(self) -> str:
        self._log.seek(0)
        text = re.sub(r"\x1b\[[0-9;]*m", "", self._log.read().decode(errors="replace"))
        last = [ln.split(": ", 1)[-1] for ln in text.splitlines() if ln.strip()]
        return last[-1][-200:] if last else "no output"

    def _fetch_page(self) -> bytes:
        """rerun's page with ``PAGE_JS`` after the viewer's script (a page without that script
        is a rerun this server does not know: one line, not a page that loads no data)."""
        conn = http.client.HTTPConnection("127.0.0.1", self.private[0], timeout=self.start_timeout)
        try:
            conn.request("GET", "/")
            answer = conn.getresponse()
            page = answer.read(1 << 24)
        except (OSError, http.client.HTTPException) as exc:
            raise NonschwError(f"rerun's web viewer did not serve its page: {exc}") from None
        finally:
            conn.close()
        if answer.status != 200 or page.count(PAGE_HOOK) != 1:
            raise NonschwError(f"rerun's web page is not the one view --web knows (no {PAGE_HOOK.decode()} in it)")
        return page.replace(PAGE_HOOK, PAGE_HOOK + b'<script src="nonschw-ti.js"></script>')

    def wait(self) -> int:
        """Until the rerun process ends; Ctrl-C (and, in the main thread, SIGTERM) raise
        KeyboardInterrupt, and leaving the context then stops rerun."""
        if threading.current_thread() is not threading.main_thread():
            return self.proc.wait()
        # Ctrl-C stops the viewer even where this process was started with SIGINT ignored (a
        # background job of a script), as a scan's Ctrl-C guard does
        previous = signal.signal(signal.SIGTERM, interrupt), signal.signal(signal.SIGINT, interrupt)
        try:
            return self.proc.wait()
        finally:
            signal.signal(signal.SIGTERM, previous[0])
            signal.signal(signal.SIGINT, previous[1])

    def stop(self) -> None:
        """Close our ports, then terminate rerun: its whole process group (the ``rerun`` of a
        virtual environment is a Python launcher that starts the real program as its child), and
        wait for its ports to close."""
        proxies, self.proxies = self.proxies, []
        for proxy in proxies:
            proxy.close()
        if self.proc is None or self.proc.poll() is not None and not _listening(self.private[0]):
            return
        for sig, patience in ((signal.SIGTERM, 10.0), (signal.SIGKILL, 5.0)):
            try:
                os.killpg(self.proc.pid, sig)
            except ProcessLookupError:
                pass
            deadline = time.monotonic() + patience
            while time.monotonic() < deadline and (self.proc.poll() is None or any(map(_listening, self.private))):
                time.sleep(0.1)
            if self.proc.poll() is not None and not _listening(self.private[0]):
                break
        self.proc.wait()
        try:  # (anything rerun started and left in its group)
            os.killpg(self.proc.pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass

    def __exit__(self, *exc) -> None:
        self.stop()
        self._log.close()
