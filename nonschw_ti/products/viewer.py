"""Serving recordings in rerun's web viewer (``nonschw-ti view --web``, the browser test): the
rerun program as a child process that dies with its parent, behind a small proxy of ours.

rerun's own servers (the page and its files, and the recordings: rerun's gRPC-web proxy, which
also takes writes, ``WriteMessages``) check neither a token nor the ``Host``; so rerun listens on
two private ports of 127.0.0.1 only, and what the user reaches is ``ViewerProxy`` on ``--bind``:
``port`` (the page) and ``port + 1`` (the recordings). It serves a request only with a ``Host``
that names this machine (``web.allowed_hosts``), an ``Origin``, where one is sent, of the
page (``http://HOST:port``, on both ports), and the run's secret token as the first segment of
the path (``/TOKEN/...``, printed once in the address); it strips the token, passes a request on
with its (small) body read whole, and streams rerun's answer back unbuffered (``ReadMessages`` is
an answer that lasts as long as the page is open). The viewer's page takes the token along by itself for its own files
(relative addresses); its gRPC-web requests go to fixed paths (``/rerun.sdk_comms.v1alpha1...``,
the address must end in ``/proxy``) and carry no header or cookie of ours, so the page gets one
script of ours (``PAGE_JS``, no stored text in it) that puts the token in front of those paths.
A malformed request is answered 4xx, never a traceback. rerun's own ports stay open to the users
of this machine (nothing keeps them out of a loopback port); docs/replay.md#view-web has the rest.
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
from .web import allowed_hosts, interrupt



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


#: The one script of ours in rerun's page: the viewer's gRPC-web requests (fixed paths on the
#: recordings' port) get the page's first path segment, the run's token, in front (module doc).
PAGE_JS = """// nonschw-ti view --web: the recordings' requests carry the run's token, as the page's own do.
(() => {
  const token = "/" + location.pathname.split("/")[1];
  const fetch0 = window.fetch.bind(window);
  window.fetch = async (input, init) => {
    const request = input instanceof Request;
    const url = new URL(request ? input.url : String(input), location.href);
    if (url.pathname.startsWith("/rerun.")) {
      url.pathname = token + url.pathname;
      if (!request) {
        input = url.href;
      } else {  // (the body read first: a Request made from a Request streams it, which HTTP/1.1 cannot)
        const body = ["GET", "HEAD"].includes(input.method) ? undefined : await input.arrayBuffer();
        input = new Request(url.href, {method: input.method, headers: input.headers, body, mode: input.mode,
                                       credentials: input.credentials, cache: input.cache,
                                       redirect: input.redirect, signal: input.signal});
      }
    }
    return fetch0(input, init);
  };
})();
"""
#: Where ``PAGE_JS`` goes in rerun's page: before the viewer's own script.
PAGE_HOOK = b'<script src="re_viewer.js"></script>'
#: Sent with every answer: the browser keeps to the types sent, no other site frames the viewer.
HEADERS = {"X-Content-Type-Options": "nosniff", "Content-Security-Policy": "frame-ancestors 'none'"}
#: Request headers that concern one connection only (not forwarded, either way).
HOP = {"connection", "keep-alive", "proxy-connection", "te", "trailer", "transfer-encoding", "upgrade",
       "proxy-authorization", "proxy-authenticate", "expect"}
#: The methods served on each port (the page's files are read; gRPC-web is POST, with CORS preflights).
METHODS = {"page": {"GET", "HEAD"}, "recordings": {"POST", "OPTIONS"}}
#: The largest request body forwarded (the viewer's ``ReadMessages`` sends 5 bytes; rerun's SDK
#: writes with native gRPC, HTTP/2, which does not come this way).
MAX_BODY = 1 << 20
CHUNK = 1 << 16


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
    """One of the two ports the user reaches (module doc): checks each request, then forwards it,
    without the token, to rerun's ``upstream`` port on 127.0.0.1 and streams the answer back."""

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


class _ProxyHandler(http.server.BaseHTTPRequestHandler):
    """The requests to one port of a ``ViewerProxy`` (``proxy``, its ``viewer`` and ``page_port``:
    whether this is the page's port; set by ``_handler``): checked, then forwarded."""

    timeout = 60  # (a connection that stops sending mid-request is dropped)
    protocol_version = "HTTP/1.1"  # (the answers are streamed, chunked)
    default_request_version = "HTTP/1.0"  # (an answer to a bad request line has a status line too)
    error_content_type, error_message_format = "text/plain; charset=utf-8", "%(code)d %(message)s\n"

    def log_message(self, *args):  # (quiet: the command prints what matters)
        pass

    def parse_request(self):
        """The standard parse, after a request line of other than three words (HTTP/0.9's
        ``GET /``, a blank line) is refused; and one ``Host`` only."""
        self.command, self.request_version = None, self.default_request_version
        self.requestline = str(self.raw_requestline, "iso-8859-1").rstrip("\r\n")
        if len(self.requestline.split()) != 3:
            self.send_error(400, "bad request line")
            return False
        if not super().parse_request():
            return False
        if len(self.headers.get_all("Host") or []) > 1:
            self.send_error(400, "more than one Host")
            return False
        return True

    def handle_expect_100(self):  # (no "100 Continue" before the checks: the body is read after them)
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
        if host in self.viewer.hosts[self.proxy.port]:
            return True
        local = self.connection.getsockname()[0]
        return host in (f"{local}:{self.proxy.port}", f"[{local}]:{self.proxy.port}")

    def _origin_ok(self, host: str) -> bool:
        """No ``Origin`` (not a browser's cross-site request), or the page's: the host of this
        request on the page's port (the recordings' port is another origin to the browser)."""
        origin = self.headers.get("Origin")
        if origin is None:
            return True
        name = host.rsplit(":", 1)[0] if host.endswith(f":{self.proxy.port}") else host
        return origin.strip().lower() == f"http://{name}:{self.viewer.port}"

    def _path(self):
        """The path without the token, or None after a 4xx answer."""
        if not re.fullmatch(r"/[\x21-\x7e]*", self.path):  # (a path, in printable ASCII: no absolute URL)
            return self._send(400, "bad request")
        host = (self.headers.get("Host") or "").strip().lower()
        if not self._host_ok(host):
            return self._send(403, "unknown Host")
        if not self._origin_ok(host):
            return self._send(403, "cross-origin request")
        first, slash, rest = self.path[1:].partition("/")
        if not (slash and hmac.compare_digest(first.encode("utf-8", "replace"), self.viewer.token.encode())):
            return self._send(403, "no or wrong token: open the address the command printed")
        return "/" + rest

    def _body(self):
        """The whole request body (b"" for none), or None after a 4xx answer. Read before
        anything goes to rerun, so that rerun sees only whole bodies with their length (its
        page server aborts, taking the viewer with it, on a body cut short); the page's port
        takes none at all (a page and its files are only read)."""
        chunked = (self.headers.get("Transfer-Encoding") or "").strip().lower()
        size = (self.headers.get("Content-Length") or "0").strip()
        if chunked and (chunked != "chunked" or "Content-Length" in self.headers):
            return self._send(400, "bad Transfer-Encoding")
        if not chunked and not re.fullmatch(r"[0-9]{1,12}", size):
            return self._send(400, "bad Content-Length")
        if self.page_port and (chunked or int(size)):
            return self._send(400, "no request body here")
        if not chunked and int(size) > MAX_BODY:
            return self._send(413, "too large")
        try:
            return self._chunks() if chunked else self._exactly(int(size))
        except ValueError as exc:
            return self._send(413 if "large" in str(exc) else 400, f"bad request body: {exc}")

    def _exactly(self, size: int) -> bytes:
        body = self.rfile.read(size)
        if len(body) != size:
            raise ValueError("shorter than its Content-Length")
        return body

    def _chunks(self) -> bytes:
        pieces, total = [], 0
        while True:
            line = self.rfile.readline(100).split(b";")[0].strip()
            if not re.fullmatch(rb"[0-9a-fA-F]{1,8}", line):
                raise ValueError("bad chunk size")
            size = int(line, 16)
            total += size
            if total > MAX_BODY:
                raise ValueError("too large")
            if size == 0:
                for _ in range(100):  # (trailers: read, not forwarded)
                    if not self.rfile.readline(8192).strip():
                        return b"".join(pieces)
                raise ValueError("too many trailers")
            pieces.append(self._exactly(size))
            if self.rfile.read(2) != b"\r\n":
                raise ValueError("bad chunk")

    def _forward(self):
        path = self._path()
        if path is None:
            return
        if self.command not in METHODS["page" if self.page_port else "recordings"]:
            return self._send(405, "method not allowed")
        if not self.page_port and path.rsplit("/", 1)[-1].startswith("Write"):
            return self._send(403, "the recordings are only read here")  # (the viewer never writes)
        body = self._body()
        if body is None:
            return
        if self.page_port and path.split("?", 1)[0] in ("/", "/index.html"):
            return self._reply(200, self.viewer.page, "text/html")
        if self.page_port and path == "/nonschw-ti.js":
            return self._reply(200, PAGE_JS.encode(), "text/javascript")
        headers = {k: v for k, v in self.headers.items() if k.lower() not in HOP | {"host", "content-length"}}
        headers["Host"] = f"127.0.0.1:{self.proxy.upstream}"
        upstream = http.client.HTTPConnection("127.0.0.1", self.proxy.upstream, timeout=None)
        try:
            try:
                upstream.request(self.command, path, body=body or None, headers=headers)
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
    viewer = proxy.viewer
    page_port = proxy.port == viewer.port
    return type("Handler", (_ProxyHandler,), {"proxy": proxy, "viewer": viewer, "page_port": page_port})


class WebViewer:
    """rerun's web viewer serving recordings, a context manager around
    ``rerun --serve-web FILE.rrd ... --web-viewer-port P --port Q --bind 127.0.0.1`` (two private
    free ports) and the two ``ViewerProxy``s in front of it: the web page on ``port``, the
    recordings on ``port + 1``, both on ``bind`` and both asking for the run's ``token``; no
    browser is opened. Entering waits until rerun listens; leaving stops the proxies and rerun."""

    def __init__(self, paths, port: int = 9090, bind: str = "127.0.0.1", *, start_timeout: float = 30.0):
        if not 1 <= port <= 65534:
            raise NonschwError(f"--port {port}: choose a port from 1 to 65534 (the recordings use the next one)")
        self.paths = [pathlib.Path(p) for p in paths]
        self.port, self.grpc_port, self.bind = port, port + 1, resolve_bind(bind)
        self.start_timeout = start_timeout
        self.token = secrets.token_urlsafe(24)  # (the run's secret: module doc)
        self.private = (0, 0)  # (rerun's own ports on 127.0.0.1, chosen on entering)
        self.proc, self.proxies, self.page = None, [], b""

    @property
    def command(self) -> list[str]:
        return [rerun_program(), "--serve-web", *map(str, self.paths), "--web-viewer-port", str(self.private[0]),
                "--port", str(self.private[1]), "--bind", "127.0.0.1"]

    @property
    def host(self) -> str:
        """The host of the page's address: localhost where that reaches the viewer (127.0.0.1, ::1,
        every interface), else the one address it listens on."""
        if self.bind in ("127.0.0.1", "::1", "0.0.0.0", "::"):
            return "localhost"
        return f"[{self.bind}]" if ":" in self.bind else self.bind

    @property
    def url(self) -> str:
        """The page to open, with the run's token (on this machine, or wherever both ports are
        forwarded to); the recordings' address in it must end in /proxy (the viewer's rule)."""
        proxy = urllib.parse.quote(f"rerun+http://{self.host}:{self.grpc_port}/proxy", safe="")
        return f"http://{self.host}:{self.port}/{self.token}/?url={proxy}"

    def remote_hint(self) -> str:
        """How to open the page from another machine."""
        if self.bind in ("0.0.0.0", "::"):
            return "from another machine, put this machine's name in place of localhost (twice)"
        if not ipaddress.ip_address(self.bind).is_loopback:
            return f"from another machine, open the same address (the viewer listens on {self.bind} only)"
        target = "localhost" if self.bind == "127.0.0.1" else self.host
        return ("from another machine, forward both ports first: ssh "
                + " ".join(f"-L {p}:{target}:{p}" for p in (self.port, self.grpc_port)) + " THIS_HOST")

    def __enter__(self) -> "WebViewer":

        for port in (self.port, self.grpc_port):
            if not _port_free(self.bind, port):
                raise NonschwError(f"port {port} on {self.bind} is in use; choose other ports with --port")
        self.hosts = {p: allowed_hosts(self.bind, p) for p in (self.port, self.grpc_port)}
        self._log = tempfile.TemporaryFile()
        try:
            self.private = _free_port(), _free_port()
            self.proxies = [ViewerProxy(self, p, up) for p, up in zip((self.port, self.grpc_port), self.private)]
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
        """rerun's page with ``PAGE_JS`` before the viewer's script (a page without that script
        is a rerun this proxy does not know: one line, not a page that loads no data)."""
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
        return page.replace(PAGE_HOOK, b'<script src="nonschw-ti.js"></script>' + PAGE_HOOK)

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
