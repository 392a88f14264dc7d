"""``explore --web`` against another site in the same browser and against junk: a journal's name
is text in the page, never markup; a foreign ``Host`` (DNS rebinding), a foreign ``Origin`` or a
missing or wrong token is refused; a malformed request is answered 4xx without a traceback; and
Ctrl-C stops the command even where it was started with SIGINT ignored. The server runs in this
process on a stored 6 x 6 map (no browser; ``test_explore_browser.py`` drives the page itself).
"""
import html
import os
import pathlib
import queue
import re
import shutil
import signal
import socket
import subprocess
import sys
import threading

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

pytest.importorskip("rerun_notebook", reason="explore --web needs the 'explore' extra (rerun-notebook)")

from nonschw_ti.products import explore_web  # noqa: E402
from nonschw_ti.products.explore import Explorer  # noqa: E402
from nonschw_ti.products.explore_web import ExploreServer, allowed_hosts  # noqa: E402
from nonschw_ti.scan import read_dataset  # noqa: E402

MAP = pathlib.Path(__file__).resolve().parents[1] / "data" / "map_Q_k0.mcap"
HOSTILE = "</title><script>alert(1)</script>"
STATUS = re.compile(rb"HTTP/1\.[01] ([0-9]{3}) ")


def _refused(answer: bytes) -> bool:
    """A status line of a refusal: 4xx, or 505 (the standard's answer to HTTP/2 or /9.9 spoken in
    HTTP/1 form: "version not supported", not a failure)."""
    match = STATUS.match(answer)
    return bool(match) and (400 <= int(match[1]) < 500 or int(match[1]) == 505)


@pytest.fixture(scope="module")
def server():
    """A served map named ``HOSTILE``, one image sent (the data channel answers at once), and
    every failure of a request the handler did not answer itself recorded in ``failures``."""
    ds = read_dataset(MAP)
    ds.meta["name"] = HOSTILE
    s = ExploreServer(Explorer(ds), port=0)
    s.failures = []
    s.httpd.handle_error = lambda request, address: s.failures.append(sys.exc_info()[1])
    s.push(b"image")
    thread = threading.Thread(target=s.httpd.serve_forever, daemon=True)
    thread.start()
    yield s
    s.close()


@pytest.fixture(autouse=True)
def short_poll(monkeypatch):
    monkeypatch.setattr(explore_web, "POLL_S", 0.2)


@pytest.fixture(autouse=True)
def fresh_failures(request):
    """Each test sees only its own requests' failures."""
    if "server" in request.fixturenames:
        request.getfixturevalue("server").failures.clear()


def _raw(port: int, data: bytes, host: str = "127.0.0.1") -> bytes:
    """The whole answer to ``data`` sent as it is (our end of the connection closed for writing,
    so a body shorter than announced is not waited for)."""
    with socket.create_connection((host, port), timeout=10) as s:
        s.sendall(data)
        s.shutdown(socket.SHUT_WR)
        chunks = []
        while chunk := s.recv(65536):
            chunks.append(chunk)
    return b"".join(chunks)


def _request(server, method="GET", path="/", headers=None, body=b"", host=None):
    """(status, headers text, body) of one request; ``Host`` is this server's unless given."""
    headers = {"Host": f"127.0.0.1:{server.port}" if host is None else host, **(headers or {})}
    if body or method == "POST":
        headers.setdefault("Content-Length", str(len(body)))
    head = f"{method} {path} HTTP/1.1\r\n" + "".join(f"{k}: {v}\r\n" for k, v in headers.items()) + "\r\n"
    answer = _raw(server.port, head.encode("latin-1") + body)
    top, _, rest = answer.partition(b"\r\n\r\n")
    match = STATUS.match(top)
    assert match, answer[:200]
    return int(match[1]), top.decode("latin-1"), rest


def _drain(q: queue.Queue) -> list:
    found = []
    while not q.empty():
        found.append(q.get_nowait())
    return found


def test_a_hostile_journal_name_is_text_in_the_page_never_markup(server):
    code, head, page = _request(server)
    assert code == 200
    assert html.escape(HOSTILE).encode() in page and b"alert(1)</script>" not in page
    assert re.findall(rb"<script[^>]*>", page) == [b'<script type="module" src="/page.js">']  # (none inline)
    assert "script-src 'self' 'wasm-unsafe-eval';" in head and "default-src 'none'" in head
    assert "X-Content-Type-Options: nosniff" in head
    for path in ("/page.js", "/widget.js", "/data?after=0"):  # (what else is served carries the same)
        _, head, _ = _request(server, path=path, headers={"X-Token": server.token})
        assert "X-Content-Type-Options: nosniff" in head and "default-src 'none'" in head
    assert not server.failures


@pytest.mark.parametrize("host", ["evil.example:{port}", "localhost:1", "localhost", "127.0.0.1.evil.example:{port}",
                                  "", "{port}", "127.0.0.1:{port}@evil.example"])
def test_a_foreign_host_is_refused(server, host):
    """DNS rebinding: a page of evil.example, its name pointed at 127.0.0.1, reads nothing."""
    for path in ("/", "/data?after=0", "/widget.js"):
        code, _, _ = _request(server, path=path, headers={"X-Token": server.token}, host=host.format(port=server.port))
        assert code == 403, (host, path)
    assert not server.failures


def test_the_loopback_names_with_the_port_are_served(server):
    for host in ("localhost", "127.0.0.1", "[::1]", "LOCALHOST"):
        assert _request(server, host=f"{host}:{server.port}")[0] == 200, host
    answer = _raw(server.port, b"GET / HTTP/1.0\r\n\r\n")  # (no Host at all)
    assert answer.startswith(b"HTTP/1.0 403 "), answer[:100]


def test_on_every_interface_the_machines_own_names_and_addresses_are_served():
    """Bound to 0.0.0.0: this machine's host name and the address a request came in on (typed in,
    no rebinding) are served, other names not."""
    port = 45678
    hosts = allowed_hosts("0.0.0.0", port)
    assert f"{socket.gethostname().lower()}:{port}" in hosts and f"localhost:{port}" in hosts
    assert not any("evil" in h for h in hosts)
    s = ExploreServer(Explorer(read_dataset(MAP)), port=0, bind="0.0.0.0")
    threading.Thread(target=s.httpd.serve_forever, daemon=True).start()
    try:
        for host, expected in ((f"127.0.0.2:{s.port}", 200), (f"127.0.0.3:{s.port}", 403),
                               (f"evil.example:{s.port}", 403)):
            answer = _raw(s.port, f"GET / HTTP/1.1\r\nHost: {host}\r\n\r\n".encode(), host="127.0.0.2")
            assert answer.startswith(f"HTTP/1.0 {expected} ".encode()), (host, answer[:100])
    finally:
        s.close()


@pytest.mark.parametrize("origin", ["http://evil.example", "null", "http://localhost:{port}", "https://127.0.0.1:{port}"])
def test_a_cross_origin_event_is_refused_and_not_queued(server, origin):
    """A form or fetch of another site (text/plain: no preflight), even with the right token."""
    _drain(server.events)
    code, _, _ = _request(server, "POST", "/event", {"Origin": origin.format(port=server.port), "X-Token": server.token,
                                                      "Content-Type": "text/plain"}, b'{"type": "selection_change"}')
    assert code == 403 and server.events.empty()
    code, _, _ = _request(server, "POST", "/event", {"Origin": f"http://127.0.0.1:{server.port}",
                                                      "X-Token": server.token}, b"same origin")
    assert code == 204 and _drain(server.events) == ["same origin"]


@pytest.mark.parametrize("token", [None, "", "wrong", "{token}x", "{short}", "\u00e9t\u00e9"])
def test_the_data_and_the_events_need_the_runs_token(server, token):
    _drain(server.events)
    headers = {} if token is None else {"X-Token": token.format(token=server.token, short=server.token[:-1])}
    assert _request(server, path="/data?after=0", headers=headers)[0] == 403
    assert _request(server, path=f"/data?after=0&token={server.token}", headers=headers)[0] == 403  # (header only)
    assert _request(server, "POST", "/event", headers, b"event")[0] == 403
    assert server.events.empty()


def test_the_runs_token_opens_the_data_and_the_events(server):
    _drain(server.events)
    code, head, body = _request(server, path="/data?after=0", headers={"X-Token": server.token})
    assert code == 200 and body == b"image" and "x-next: 1" in head
    assert _request(server, path="/data?after=1", headers={"X-Token": server.token})[0] == 204  # (nothing newer)
    assert _request(server, "POST", "/event", {"X-Token": server.token}, b"event")[0] == 204
    assert _drain(server.events) == ["event"]
    assert server.url.startswith(f"http://localhost:{server.port}/?token=") and server.url.endswith(server.token)


MALFORMED = [
    b"GET /data?after=-5 HTTP/1.1\r\n", b"GET /data?after=abc HTTP/1.1\r\n", b"GET /data?after=2 HTTP/1.1\r\n",
    b"GET /data?after=" + b"9" * 5000 + b" HTTP/1.1\r\n", b"GET /data?after=1&after=0 HTTP/1.1\r\n",
    b"GET /data?after=%zz HTTP/1.1\r\n", b"GET /data?after=%ff HTTP/1.1\r\n", b"GET /%ff%fe HTTP/1.1\r\n",
    b"GET //evil.example/ HTTP/1.1\r\n", b"GET http://evil.example/ HTTP/1.1\r\n", b"GET * HTTP/1.1\r\n",
    b"GET /widget.js/../../etc/passwd HTTP/1.1\r\n", b"GET //[ HTTP/1.1\r\n", b"GET / HTTP/9.9\r\n",
    b"GET / HTTP/x\r\n", b"GET /\r\n", b"FOO /\r\n", b"\r\n", b"GET\r\n", b"G\x00T / HTTP/1.1\r\n",
    b"DELETE /event HTTP/1.1\r\n", b"OPTIONS /event HTTP/1.1\r\n", b"PUT / HTTP/1.1\r\n", b"POST /data HTTP/1.1\r\n",
    b"GET /" + b"a" * 70000 + b" HTTP/1.1\r\n",
]
BAD_LENGTHS = ["abc", "-5", "", " ", "1e3", "0x10", "99999999999999999999", "2000000", "12", "5, 5", "\u00bd"]


@pytest.mark.parametrize("line", MALFORMED, ids=lambda b: b[:40].decode("latin-1"))
def test_a_malformed_request_is_answered_4xx_without_a_traceback(server, line):
    head = line + f"Host: 127.0.0.1:{server.port}\r\nX-Token: {server.token}\r\n\r\n".encode()
    answer = _raw(server.port, head)
    assert _refused(answer), answer[:200]
    assert not server.failures


@pytest.mark.parametrize("length", BAD_LENGTHS)
def test_a_bad_content_length_is_answered_4xx_and_queues_nothing(server, length):
    _drain(server.events)
    head = (f"POST /event HTTP/1.1\r\nHost: 127.0.0.1:{server.port}\r\nX-Token: {server.token}\r\n"
            f"Content-Length: {length}\r\n\r\nshort").encode("utf-8")
    answer = _raw(server.port, head)
    match = STATUS.match(answer)
    assert match and 400 <= int(match[1]) < 500, (length, answer[:200])
    assert server.events.empty() and not server.failures
    chunked = (f"POST /event HTTP/1.1\r\nHost: 127.0.0.1:{server.port}\r\nX-Token: {server.token}\r\n"
               "Transfer-Encoding: chunked\r\n\r\n5\r\nhello\r\n0\r\n\r\n").encode()
    assert _raw(server.port, chunked).startswith(b"HTTP/1.0 411 ")


_text = st.text(st.characters(codec="latin-1", exclude_characters="\r\n"), max_size=40)


@settings(max_examples=150, deadline=None, suppress_health_check=list(HealthCheck))
@given(method=st.one_of(st.sampled_from(["GET", "POST", "HEAD", "PUT", "OPTIONS"]), _text),
       path=st.one_of(st.sampled_from(["/", "/data", "/event", "/widget.css", "/page.js"]),
                      st.text(st.sampled_from("/?&=%afterAFzx0-19.[]@:#"), max_size=30), _text),
       version=st.sampled_from(["HTTP/1.1", "HTTP/1.0", "", "HTTP/2", "HTTP/1.1 extra"]),
       headers=st.lists(st.tuples(st.sampled_from(["Host", "Origin", "X-Token", "Content-Length", "Content-Type",
                                                   "Transfer-Encoding", "Expect"]), _text), max_size=4),
       own=st.booleans(), body=st.binary(max_size=40))
def test_arbitrary_requests_get_a_status_line_and_never_a_traceback(server, method, path, version, headers, own,
                                                                     body):
    """Whatever the request line and headers, the answer is a status line, 2xx or 4xx, and the
    handler never fails."""
    _drain(server.events)
    lines = [f"{method} {path} {version}".rstrip()]
    if own:  # (this server's Host and token, so the checks behind them are reached too)
        lines += [f"Host: 127.0.0.1:{server.port}", f"X-Token: {server.token}"]
    lines += [f"{k}: {v}" for k, v in headers]
    answer = _raw(server.port, ("\r\n".join(lines) + "\r\n\r\n").encode("latin-1") + body)
    assert _refused(answer) or re.match(rb"HTTP/1\.0 2[0-9][0-9] ", answer), answer[:200]
    assert not server.failures


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_ctrl_c_stops_the_command_started_with_sigint_ignored(tmp_path):
    """A script's background job (``cmd &``) starts with SIGINT ignored; the command handles it
    anyway (as ``view --web`` does) and exits with code 130."""
    journal = shutil.copy(MAP, tmp_path / "map.mcap")
    port = _free_port()
    proc = subprocess.Popen([sys.executable, "-m", "nonschw_ti", "explore", str(journal), "--web", "--port", str(port)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN),
                            env=dict(os.environ, TI_SKIP_VERSION_CHECK="ON"))
    try:
        lines = [proc.stdout.readline() for _ in range(4)]  # (the address, the hint, "select a cell ...")
        assert lines[1].strip().startswith(f"http://localhost:{port}/?token="), lines
        assert "select a cell" in lines[3], lines
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=30)  # (a hang guard: it takes well under a second)
        assert proc.returncode == 130, (proc.returncode, proc.stdout.read())
    finally:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        proc.wait()
