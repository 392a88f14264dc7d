"""What the two pages this package serves (``explore --web``, ``view --web``) share: the ``Host``
headers they answer (no DNS rebinding) and the signal handler that makes Ctrl-C and SIGTERM
stop them, even in a process started with SIGINT ignored (a background job of a script)."""
from __future__ import annotations

import socket


def interrupt(signum, frame):
    raise KeyboardInterrupt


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
