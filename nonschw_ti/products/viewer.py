"""Serving recordings in rerun's web viewer (``nonschw-ti view --web``, the browser test): the
rerun program as a child process that dies with its parent, on checked ports and addresses.

The page and the recordings are rerun's own server: no stored text of ours becomes markup (the
address is the only thing built here, percent-encoded), but rerun checks neither a token nor the
``Host``, and its gRPC port takes writes (``WriteMessages``); hence 127.0.0.1 by default, and
docs/replay.md#view-web says what that leaves open.
"""
from __future__ import annotations

import errno
import ipaddress
import os
import pathlib
import re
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


def _interrupt(signum, frame):
    raise KeyboardInterrupt


class WebViewer:
    """rerun's web viewer serving recordings, a context manager around
    ``rerun --serve-web FILE.rrd ... --web-viewer-port PORT --port PORT+1 --bind BIND``: the web
    page on ``port``, the recordings (rerun's gRPC proxy) on ``port + 1``; no browser is opened.
    Entering waits until both ports listen; leaving terminates the rerun process."""

    def __init__(self, paths, port: int = 9090, bind: str = "127.0.0.1", *, start_timeout: float = 30.0):
        if not 1 <= port <= 65534:
            raise NonschwError(f"--port {port}: choose a port from 1 to 65534 (the recordings use the next one)")
        self.paths = [pathlib.Path(p) for p in paths]
        self.port, self.grpc_port, self.bind = port, port + 1, resolve_bind(bind)
        self.start_timeout = start_timeout
        self.proc = None

    @property
    def command(self) -> list[str]:
        return [rerun_program(), "--serve-web", *map(str, self.paths), "--web-viewer-port", str(self.port),
                "--port", str(self.grpc_port), "--bind", self.bind]

    @property
    def host(self) -> str:
        """The host of the page's address: localhost where that reaches the viewer (127.0.0.1, ::1,
        every interface), else the one address it listens on."""
        if self.bind in ("127.0.0.1", "::1", "0.0.0.0", "::"):
            return "localhost"
        return f"[{self.bind}]" if ":" in self.bind else self.bind

    @property
    def url(self) -> str:
        """The page to open (on this machine, or wherever both ports are forwarded to)."""
        proxy = urllib.parse.quote(f"rerun+http://{self.host}:{self.grpc_port}/proxy", safe="")
        return f"http://{self.host}:{self.port}/?url={proxy}"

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
        self._log = tempfile.TemporaryFile()
        self.proc = subprocess.Popen(self.command, stdin=subprocess.DEVNULL, stdout=self._log, stderr=self._log,
                                     start_new_session=True,  # Ctrl-C reaches us, and we stop rerun
                                     preexec_fn=die_with_parent, env=child_env())  # (even when we are killed)
        deadline = time.monotonic() + self.start_timeout
        while not (_listening(self.port, self.bind) and _listening(self.grpc_port, self.bind)):
            if self.proc.poll() is not None or time.monotonic() > deadline:
                self.stop()
                self._log.seek(0)
                text = re.sub(r"\x1b\[[0-9;]*m", "", self._log.read().decode(errors="replace"))
                self._log.close()
                last = [ln.split(": ", 1)[-1] for ln in text.splitlines() if ln.strip()]
                raise NonschwError(f"rerun's web viewer did not start: {last[-1][-200:] if last else 'no output'}")
            time.sleep(0.1)
        return self

    def wait(self) -> int:
        """Until the rerun process ends; Ctrl-C (and, in the main thread, SIGTERM) raise
        KeyboardInterrupt, and leaving the context then stops rerun."""
        if threading.current_thread() is not threading.main_thread():
            return self.proc.wait()
        # Ctrl-C stops the viewer even where this process was started with SIGINT ignored (a
        # background job of a script), as a scan's Ctrl-C guard does
        previous = signal.signal(signal.SIGTERM, _interrupt), signal.signal(signal.SIGINT, _interrupt)
        try:
            return self.proc.wait()
        finally:
            signal.signal(signal.SIGTERM, previous[0])
            signal.signal(signal.SIGINT, previous[1])

    def stop(self) -> None:
        """Terminate rerun: its whole process group (the ``rerun`` of a virtual environment is a
        Python launcher that starts the real program as its child), then wait for the ports to close."""
        if self.proc is None or self.proc.poll() is not None and not _listening(self.port, self.bind):
            return
        for sig, patience in ((signal.SIGTERM, 10.0), (signal.SIGKILL, 5.0)):
            try:
                os.killpg(self.proc.pid, sig)
            except ProcessLookupError:
                pass
            deadline = time.monotonic() + patience
            while time.monotonic() < deadline and (self.proc.poll() is None or _listening(self.port, self.bind)
                                                   or _listening(self.grpc_port, self.bind)):
                time.sleep(0.1)
            if self.proc.poll() is not None and not _listening(self.port, self.bind):
                break
        self.proc.wait()

    def __exit__(self, *exc) -> None:
        self.stop()
        self._log.close()
