"""``view --web`` against another site in the same browser, against junk and against the other
users of this machine: rerun holds no recording (it is started without files, its gRPC relay is
empty); our server (``viewer.ViewerProxy``) serves the recordings' bytes itself and rerun's page
(with our one script) through, and refuses a foreign ``Host`` (DNS rebinding), a foreign ``Origin`` and a missing or
wrong token, answers a malformed request 4xx without a traceback and takes no request body; and
Ctrl-C stops the command, and rerun with it, even where it was started with SIGINT ignored. The
viewer runs in this process on the stored fig06a recording (no browser: ``test_browser.py`` loads
the page).
"""
import os
import pathlib
import re
import signal
import socket
import subprocess
import sys
import time
import urllib.parse

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from nonschw_ti.products.export import export_rrd
from nonschw_ti.products.viewer import WebViewer

DATA = pathlib.Path(__file__).resolve().parents[1] / "data"
STATUS = re.compile(rb"HTTP/1\.[01] ([0-9]{3}) ")
REC = "/recordings/fig06a.rrd"
READ = "/rerun.sdk_comms.v1alpha1.MessageProxyService/ReadMessages"
WRITE = "/rerun.sdk_comms.v1alpha1.MessageProxyService/WriteMessages"
GRPC = {"Content-Type": "application/grpc-web+proto", "X-Grpc-Web": "1"}
EMPTY = b"\x00\x00\x00\x00\x00"  # (a gRPC-web frame: an empty message)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def viewer(tmp_path_factory):
    """A served recording, every failure of a request the handlers did not answer themselves
    recorded in ``failures`` (but a connection gone, which the server passes over too)."""
    rrd = export_rrd(DATA / "fig06a.mcap", tmp_path_factory.mktemp("view") / "fig06a.rrd")
    with WebViewer([rrd], port=_free_port()) as v:
        v.failures = []
        for proxy in v.proxies:
            proxy.httpd.handle_error = lambda request, address: (isinstance(sys.exc_info()[1], OSError)
                                                                 or v.failures.append(sys.exc_info()[1]))
        v.rrd = rrd
        yield v


@pytest.fixture(autouse=True)
def fresh_failures(request):
    if "viewer" in request.fixturenames:
        request.getfixturevalue("viewer").failures.clear()


def _refused(answer: bytes) -> bool:
    """A refusal's status line: 4xx, or 505 (HTTP/2 or /9.9 in HTTP/1 form: not supported)."""
    match = STATUS.match(answer)
    return bool(match) and (400 <= int(match[1]) < 500 or int(match[1]) == 505)


def _raw(port: int, data: bytes, address: str = "127.0.0.1") -> bytes:
    """The whole answer to ``data`` sent as it is (our end closed for writing)."""
    with socket.create_connection((address, port), timeout=20) as s:
        s.sendall(data)
        s.shutdown(socket.SHUT_WR)
        chunks = []
        while chunk := s.recv(65536):
            chunks.append(chunk)
    return b"".join(chunks)


def _request(port, method="GET", path="/", headers=None, body=b"", host=None):
    """(status, head, body) of one request; ``Host`` is 127.0.0.1 with ``port`` unless given."""
    headers = {"Host": f"127.0.0.1:{port}" if host is None else host, **(headers or {})}
    if body or method == "POST":
        headers.setdefault("Content-Length", str(len(body)))
    head = f"{method} {path} HTTP/1.1\r\n" + "".join(f"{k}: {v}\r\n" for k, v in headers.items()) + "\r\n"
    answer = _raw(port, head.encode("latin-1") + body)
    top, _, rest = answer.partition(b"\r\n\r\n")
    match = STATUS.match(top)
    assert match, answer[:200]
    return int(match[1]), top.decode("latin-1"), rest


def _page_origin(v) -> str:
    return f"http://127.0.0.1:{v.port}"


def test_the_printed_address_serves_rerun_s_page_with_our_one_script_and_names_the_recording(viewer):
    t, port = viewer.token, viewer.port
    recording = urllib.parse.quote(f"http://localhost:{port}/{t}{REC}", safe="")
    assert viewer.url == f"http://localhost:{port}/{t}/?url={recording}", viewer.url
    code, head, page = _request(port, path=viewer.url.split(str(port), 1)[1])
    assert code == 200 and b"Rerun" in page and "X-Content-Type-Options: nosniff" in head
    assert page.count(b'<script src="re_viewer.js"></script><script src="nonschw-ti.js"></script>') == 1
    code, head, js = _request(port, path=f"/{t}/nonschw-ti.js")
    assert code == 200 and b"send_rrd_to_channel" in js and t.encode() not in js  # (the token comes from the address)
    code, head, _ = _request(port, path=f"/{t}/re_viewer.js")
    assert code == 200 and "frame-ancestors 'none'" in head  # (rerun's own file, through the proxy)
    assert not viewer.failures


def test_the_recording_is_served_with_the_token_byte_for_byte(viewer):
    data = viewer.rrd.read_bytes()
    code, head, body = _request(viewer.port, path=f"/{viewer.token}{REC}", headers={"Origin": _page_origin(viewer)})
    assert code == 200 and body == data, (code, head, len(body), len(data))
    lower = head.lower()
    assert "content-type: application/octet-stream" in lower and f"content-length: {len(data)}" in lower, head
    assert "x-content-type-options: nosniff" in lower
    code, head, body = _request(viewer.port, "HEAD", f"/{viewer.token}{REC}")
    assert code == 200 and body == b"" and f"content-length: {len(data)}" in head.lower()
    for missing in ("/recordings/other.rrd", "/recordings/", "/recordings/../fig06a.rrd",
                    "/recordings/%2e%2e%2ffig06a.rrd", "/recordings/fig06a.rrd/x"):
        assert _request(viewer.port, path=f"/{viewer.token}{missing}")[0] == 404, missing
    assert not viewer.failures


def test_rerun_holds_no_recording_and_never_sees_the_token(viewer):
    """A local user who reaches rerun's private ports directly (nothing keeps them out of a
    loopback port) finds an empty viewer: rerun was given no file, and its gRPC relay answers
    ``ReadMessages`` with nothing (it sent the whole recording at once when it was given one)."""
    assert not any(str(viewer.rrd) in arg or viewer.rrd.name in arg or viewer.token in arg for arg in viewer.command)
    relay = viewer.private[1]
    head = (f"POST {READ} HTTP/1.1\r\nHost: 127.0.0.1:{relay}\r\n"
            + "".join(f"{k}: {v}\r\n" for k, v in GRPC.items()) + f"Content-Length: {len(EMPTY)}\r\n\r\n")
    got = b""
    with socket.create_connection(("127.0.0.1", relay), timeout=20) as s:
        s.sendall(head.encode() + EMPTY)
        s.settimeout(3)
        try:
            while chunk := s.recv(65536):
                got += chunk
        except TimeoutError:
            pass
    top, _, body = got.partition(b"\r\n\r\n")
    assert top.startswith(b"HTTP/1.1 200 "), got[:300]  # (rerun's relay, answering)
    assert len(body) < 100, body[:300]  # (no data: the recording is some 90 kB)
    assert not viewer.failures


@pytest.mark.parametrize("host", ["evil.example:{port}", "localhost:1", "localhost", "127.0.0.1.evil.example:{port}",
                                  "", "{port}", "127.0.0.1:{port}@evil.example", "localhost:{other}"])
def test_a_foreign_host_is_refused(viewer, host):
    """DNS rebinding: a page of evil.example, its name pointed at 127.0.0.1, reads nothing."""
    t, port = viewer.token, viewer.port
    for path in (f"/{t}/", f"/{t}/re_viewer.js", f"/{t}{REC}"):
        code, _, _ = _request(port, "GET", path, host=host.format(port=port, other=port + 1))
        assert code == 403, (host, path)
    assert not viewer.failures


@pytest.mark.parametrize("origin", ["http://evil.example", "null", "https://127.0.0.1:{page}",
                                    "http://127.0.0.1:{other}", "http://127.0.0.1:{page}.evil.example",
                                    "http://evil.example:{page}", "http://localhost:{page}"])
def test_a_foreign_origin_is_refused(viewer, origin):
    """Another site's fetch of the recording or of the page's files (the page's own, with the
    Host it was opened on, only)."""
    t, o = viewer.token, origin.format(page=viewer.port, other=viewer.port + 1)
    for method, path in (("GET", REC), ("HEAD", REC), ("GET", "/re_viewer.js"), ("GET", "/nonschw-ti.js"),
                         ("GET", "/")):
        assert _request(viewer.port, method, f"/{t}{path}", {"Origin": o})[0] == 403, (o, method, path)
    assert _request(viewer.port, "HEAD", f"/{t}{REC}", {"Origin": _page_origin(viewer)})[0] == 200
    assert _request(viewer.port, "GET", f"/{t}/nonschw-ti.js", {"Origin": _page_origin(viewer)})[0] == 200
    assert not viewer.failures


@pytest.mark.parametrize("token", [None, "", "wrong", "{token}x", "{short}", "\u00e9t\u00e9", "{token}{token}"])
def test_no_or_a_wrong_token_is_refused(viewer, token):
    prefix = "" if token is None else "/" + token.format(token=viewer.token, short=viewer.token[:-1])
    for method, path in (("GET", "/"), ("GET", "/re_viewer.js"), ("GET", REC), ("HEAD", REC)):
        full = (prefix + path).encode("utf-8").decode("latin-1")
        code, _, body = _request(viewer.port, method, full)
        assert code in (400, 403) and b"RRF" not in body, (token, path, code)
    assert _request(viewer.port, path=f"{REC}?token={viewer.token}")[0] == 403  # (in the path, nowhere else)
    assert _request(viewer.port, path=f"/?token={viewer.token}")[0] == 403
    assert not viewer.failures


def test_on_every_interface_the_machines_names_and_an_address_typed_in_are_served(tmp_path):
    """Bound to 0.0.0.0: the address a request came in on and this machine's name are served,
    with the page's origin on that address; other names are not."""
    rrd = export_rrd(DATA / "fig06a.mcap", tmp_path / "fig06a.rrd")
    with WebViewer([rrd], port=_free_port(), bind="0.0.0.0") as v:
        t = v.token
        for name, expected in (("127.0.0.2", 200), (socket.gethostname(), 200), ("127.0.0.3", 403),
                               ("evil.example", 403)):
            page = _raw(v.port, f"GET /{t}/ HTTP/1.1\r\nHost: {name}:{v.port}\r\n\r\n".encode(), "127.0.0.2")
            recording = _raw(v.port, (f"HEAD /{t}{REC} HTTP/1.1\r\nHost: {name}:{v.port}\r\n"
                                      f"Origin: http://{name}:{v.port}\r\n\r\n").encode(), "127.0.0.2")
            for answer in (page, recording):
                assert answer.startswith(f"HTTP/1.1 {expected} ".encode()), (name, answer[:100])


MALFORMED = [
    b"GET / HTTP/9.9\r\n", b"GET / HTTP/x\r\n", b"GET /\r\n", b"FOO /\r\n", b"\r\n", b"GET\r\n",
    b"G\x00T / HTTP/1.1\r\n", b"GET http://evil.example/ HTTP/1.1\r\n", b"GET * HTTP/1.1\r\n",
    b"GET /{t}/\x01 HTTP/1.1\r\n", b"GET /{t}/%ff%fe\xff HTTP/1.1\r\n", b"PUT /{t}/ HTTP/1.1\r\n",
    b"PUT /{t}" + REC.encode() + b" HTTP/1.1\r\n", b"DELETE /{t}" + REC.encode() + b" HTTP/1.1\r\n",
    b"POST /{t}" + WRITE.encode() + b" HTTP/1.1\r\n", b"OPTIONS /{t}" + READ.encode() + b" HTTP/1.1\r\n",
    b"CONNECT 127.0.0.1:22 HTTP/1.1\r\n",
    b"GET /{t}/" + b"a" * 70000 + b" HTTP/1.1\r\n",
    b"GET /{t}" + REC.encode() + b" HTTP/1.1\r\nContent-Length: abc\r\n",
    b"GET /{t}" + REC.encode() + b" HTTP/1.1\r\nContent-Length: -5\r\n",
    b"GET /{t}" + REC.encode() + b" HTTP/1.1\r\nContent-Length: 99999999999999\r\n",
    b"GET /{t}/ HTTP/1.1\r\nContent-Length: 50\r\n\r\nshort",
    b"GET /{t}/ HTTP/1.1\r\nTransfer-Encoding: chunked\r\n\r\nzz\r\nhello\r\n0\r\n",
    b"GET /{t}/ HTTP/1.1\r\nTransfer-Encoding: gzip\r\n",
    b"POST /{t}" + REC.encode() + b" HTTP/1.1\r\nTransfer-Encoding: chunked\r\nContent-Length: 5\r\n",
    b"GET /{t}/ HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\n",  # (two Hosts)
]


@pytest.mark.parametrize("line", MALFORMED, ids=lambda b: b[:40].decode("latin-1"))
def test_a_malformed_request_is_answered_4xx_without_a_traceback(viewer, line):
    port = viewer.port
    head = line.replace(b"{t}", viewer.token.encode()).replace(b"{port}", str(port).encode())
    if b"\r\n\r\n" not in head:
        head += f"Host: 127.0.0.1:{port}\r\nOrigin: {_page_origin(viewer)}\r\n\r\n".encode()
    else:
        head = head.replace(b"\r\n\r\n", f"\r\nHost: 127.0.0.1:{port}\r\n\r\n".encode(), 1)
    answer = _raw(port, head)
    assert _refused(answer), (line[:60], answer[:200])
    assert not viewer.failures and viewer.proc.poll() is None  # (nothing cut short reached rerun: it aborts on that)


def test_nothing_is_written_or_sent_to_rerun_s_relay_even_with_the_token(viewer):
    """The page, its files and the recordings are only read: a write, a gRPC-web call or a
    request body is refused, token or not."""
    t = viewer.token
    assert _request(viewer.port, "POST", f"/{t}{WRITE}", GRPC, EMPTY)[0] == 405
    assert _request(viewer.port, "POST", f"/{t}{READ}", GRPC, EMPTY)[0] == 405
    assert _request(viewer.port, "PUT", f"/{t}{REC}", {}, b"junk")[0] == 405
    assert _request(viewer.port, "GET", f"/{t}{REC}", {}, b"junk")[0] == 400
    assert _request(viewer.port, "GET", f"/{t}/", {"Transfer-Encoding": "chunked"}, b"3\r\nabc\r\n0\r\n\r\n")[0] == 400
    assert viewer.rrd.read_bytes() == _request(viewer.port, path=f"/{t}{REC}")[2]
    assert not viewer.failures


_text = st.text(st.characters(codec="latin-1", exclude_characters="\r\n"), max_size=40)


@settings(max_examples=120, deadline=None, suppress_health_check=list(HealthCheck))
@given(method=st.one_of(st.sampled_from(["GET", "POST", "HEAD", "PUT", "OPTIONS"]), _text),
       path=st.one_of(st.sampled_from(["/", "/{t}/", "/{t}/re_viewer.js", "/{t}/nonschw-ti.js", "/{t}" + REC,
                                       "/{t}" + WRITE, "/{t}", "/{t}/recordings/"]),
                      st.text(st.sampled_from("/?&=%azAZ0-19.[]@:#{t}"), max_size=30), _text),
       version=st.sampled_from(["HTTP/1.1", "HTTP/1.0", "", "HTTP/2", "HTTP/1.1 extra"]),
       headers=st.lists(st.tuples(st.sampled_from(["Host", "Origin", "Content-Length", "Content-Type",
                                                   "Transfer-Encoding", "Expect", "Connection", "Range"]), _text),
                        max_size=4),
       own=st.booleans(), body=st.binary(max_size=40))
def test_arbitrary_requests_get_a_status_line_and_never_a_traceback(viewer, method, path, version, headers, own,
                                                                     body):
    """Whatever the request line and headers, the answer starts with a status line, 2xx (a
    recording, or rerun's, where every check passed) or 4xx, and no handler fails."""
    port = viewer.port
    path = path.replace("{t}", viewer.token)
    lines = [f"{method} {path} {version}".rstrip()]
    if own:  # (this server's Host and the page's Origin, so the checks behind them are reached too)
        lines += [f"Host: 127.0.0.1:{port}", f"Origin: {_page_origin(viewer)}"]
    lines += [f"{k}: {v}" for k, v in headers]
    with socket.create_connection(("127.0.0.1", port), timeout=20) as s:
        s.sendall(("\r\n".join(lines) + "\r\n\r\n").encode("latin-1") + body)
        s.shutdown(socket.SHUT_WR)
        answer = s.recv(100)
        while len(answer) < 13 and (more := s.recv(100)):
            answer += more
    assert _refused(answer) or re.match(rb"HTTP/1\.1 2[0-9][0-9] ", answer), answer[:200]
    assert not viewer.failures and viewer.proc.poll() is None


def _children_groups(pid: int) -> set:
    """The process groups of the children of ``pid``."""
    groups = set()
    for entry in pathlib.Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(stat[1]) == pid:
                groups.add(int(stat[2]))
    return groups


def _group_alive(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    return True


def test_ctrl_c_stops_the_command_started_with_sigint_ignored_and_rerun_with_it(tmp_path):
    """A script's background job (``cmd &``) starts with SIGINT ignored; ``view --web`` handles it
    anyway, exits with code 130 and leaves no process of rerun's group behind."""
    rrd = export_rrd(DATA / "fig06a.mcap", tmp_path / "fig06a.rrd")
    port = _free_port()
    proc = subprocess.Popen([sys.executable, "-m", "nonschw_ti", "view", str(rrd), "--web", "--port", str(port)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN),
                            env=dict(os.environ, TI_SKIP_VERSION_CHECK="ON"))
    groups = set()
    try:
        lines = [proc.stdout.readline() for _ in range(2)]
        assert re.match(rf"http://localhost:{port}/[\w-]{{32}}/\?url=", lines[1].strip()), lines
        groups = _children_groups(proc.pid) - {proc.pid}
        assert groups, "no rerun process found"
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)  # (a hang guard: it takes about a second)
        assert proc.returncode == 130, (proc.returncode, err)
        assert err.strip().splitlines() == ["nonschw-ti view: interrupted; the web viewer is stopped"]
        assert not _group_alive(proc.pid)
        deadline = time.monotonic() + 30
        while any(map(_group_alive, groups)):
            assert time.monotonic() < deadline, f"rerun's process group {groups} is still there"
            time.sleep(0.1)
    finally:
        for pgid in groups | {proc.pid}:
            try:
                os.killpg(pgid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        proc.wait()
