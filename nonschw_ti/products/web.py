"""What the two pages this package serves (``explore --web``, ``view --web``) share: the ``Host``
headers they answer (no DNS rebinding) and the signal handler that makes Ctrl-C and SIGTERM
stop them, even in a process started with SIGINT ignored (a background job of a script)."""
from __future__ import annotations

import contextlib
import http.server
import signal
import socket
import threading


def interrupt(signum, frame):
    raise KeyboardInterrupt


@contextlib.contextmanager
def stopped_by_signals():
    """Within the block (from before the address is printed: a signal sent as soon as it is read
    must not be lost), Ctrl-C and SIGTERM raise KeyboardInterrupt in the main thread, even where
    the process was started with SIGINT ignored; the handlers are restored after."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGTERM, interrupt), signal.signal(signal.SIGINT, interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous[0])
        signal.signal(signal.SIGINT, previous[1])


def allowed_hosts(bind: str, port: int) -> set[str]:
    """The ``Host`` headers served (lower case): this machine's loopback names and the bound
    address, each with the port; on every interface (0.0.0.0, ::) also this machine's own
    names. A name of somebody else's (DNS rebinding: evil.example pointed at 127.0.0.1) is not
    among them; the address a request came in on is also allowed (``_Handler._host_ok``)."""
    names = {"localhost", "127.0.0.1", "[::1]", f"[{bind}]" if ":" in bind else bind}
    if bind in ("0.0.0.0", "::"):
        names |= {n for n in (socket.gethostname(), socket.getfqdn()) if n}
    hosts = {f"{n.lower()}:{port}" for n in names}
    if port == 80:  # (a browser leaves the default port out)
        hosts |= {n.lower() for n in names}
    return hosts


class CheckedHandler(http.server.BaseHTTPRequestHandler):
    """A request handler that answers every request with a status line: a request line of other
    than three words (HTTP/0.9's ``GET /``, a blank line: the standard library answers those
    without a status line, or not at all) and a second ``Host`` are 400; a connection that stops
    sending mid-request is dropped after ``timeout`` s; nothing is logged (the command prints
    what matters)."""

    timeout = 60
    default_request_version = "HTTP/1.0"  # (an answer to a bad request line has a status line too)
    error_content_type, error_message_format = "text/plain; charset=utf-8", "%(code)d %(message)s\n"

    def log_message(self, *args):
        pass

    def parse_request(self):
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
