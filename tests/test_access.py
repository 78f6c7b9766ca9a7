"""Who may connect, and for how long (issue 14): timeouts, connection limits, Host and Origin checks,
the token, and Viser's internal port.

Each server here is ``grasp-explorer serve`` in a subprocess on a free port, as a user starts it
(uvicorn's settings and the guarded h11 protocol only exist there), with small limits so that the
tests run in seconds.  Every test bounds its time, checks the status it gets and that
``/api/health`` still answers afterwards.  The clients here never use a proxy (``trust_env=False``,
``proxy=None``), whatever this machine's environment says.
"""

from __future__ import annotations

import re
import socket
import subprocess
import sys
import threading
import time
from typing import Optional

import httpx
import pytest
import websockets
from websockets.exceptions import InvalidStatus

from support import (EXE, ROOT, ServerProcess, free_port, get, no_asgi_errors, wait_connected, wait_for, wait_ms,
                     wait_s, ws_open)
from support.viser_wire import SUBPROTOCOL, WireClient, camera_message, encode_message

pytestmark = pytest.mark.slow  # grasp-explorer serve subprocesses and their timeouts


def primary_address() -> Optional[str]:
    """This machine's non-loopback IPv4 address, if it has one (no packet is sent)."""
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.connect(("192.0.2.1", 9))
            addr = s.getsockname()[0]
    except OSError:
        return None
    if addr.startswith("127.") or addr == "0.0.0.0":
        return None
    try:  # it must be an address of this machine we can listen on
        with socket.socket() as s:
            s.bind((addr, 0))
    except OSError:
        return None
    return addr


def refused_status(url: str, **kw) -> int:
    """The HTTP status with which opening a websocket is refused (fails if it is accepted)."""
    try:
        ws = ws_open(url, **kw)
    except InvalidStatus as exc:
        return exc.response.status_code
    ws.close()
    raise AssertionError(f"the websocket to {url} ({kw}) was accepted")


def raw_exchange(port: int, first: bytes, drip: bytes = b"", every: float = 0.25, limit: float = 20.0,
                 host: str = "127.0.0.1") -> tuple[bytes, float]:
    """Send ``first``, then ``drip`` every ``every`` seconds, until the server closes the connection:
    (what it answered, seconds until it closed)."""
    s = socket.create_connection((host, port), timeout=5)
    s.settimeout(every)
    t0 = time.monotonic()
    got = b""
    try:
        s.sendall(first)
        while time.monotonic() - t0 < limit:
            if drip:
                try:
                    s.sendall(drip)
                except OSError:
                    break
            try:
                data = s.recv(65536)
            except socket.timeout:
                continue
            except OSError:
                break
            if not data:
                break
            got += data
        return got, time.monotonic() - t0
    finally:
        s.close()


# ============================================================================ limits
HEADER_TIMEOUT = 1.5
BODY_TIMEOUT = 2.0
MAX_SESSIONS = 2  # so the explorer takes 2 + 2 websockets (ExplorerSettings.max_connections)
MAX_WEBSOCKETS = 4
MAX_CONNECTIONS = 12


@pytest.fixture(scope="module")
def limited(tmp_path_factory):
    log = tmp_path_factory.mktemp("limited") / "server.log"
    # (--ws-idle-timeout: the bare websockets of these tests are held on purpose; tests/test_idle_slots.py
    # has the idle timeouts.)
    with ServerProcess("--header-timeout", str(HEADER_TIMEOUT), "--body-timeout", str(BODY_TIMEOUT),
                       "--keep-alive-timeout", "1", "--max-sessions", str(MAX_SESSIONS),
                       "--ws-idle-timeout", f"{wait_s(60):g}",
                       "--max-connections", str(MAX_CONNECTIONS), "--allow-origin", "https://class.example",
                       log=log) as srv:
        yield srv
        no_asgi_errors(srv)


def test_slow_headers_are_answered_408_and_closed(limited):
    # A request line and half a header, then a byte every quarter second: never a full request.
    got, took = raw_exchange(limited.port, b"GET /api/health HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Slow: ", drip=b"a")
    assert got.startswith(b"HTTP/1.1 408 "), got[:200]
    assert HEADER_TIMEOUT - 0.2 < took < HEADER_TIMEOUT + 3, took
    # A connection that sends nothing at all is closed as quickly, without an answer.
    got, took = raw_exchange(limited.port, b"")
    assert got == b"" and HEADER_TIMEOUT - 0.2 < took < HEADER_TIMEOUT + 3, (got, took)
    assert limited.health() == 200
    assert "request headers not received within" in limited.log()


def test_slow_bodies_are_answered_408_and_closed(limited):
    head = (b"POST /api/validate HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\n"
            b"Content-Length: 5000\r\n\r\n{\"model\": ")
    got, took = raw_exchange(limited.port, head, drip=b" ")
    assert got.startswith(b"HTTP/1.1 408 "), got[:200]
    assert BODY_TIMEOUT - 0.2 < took < BODY_TIMEOUT + 3, took
    assert limited.health() == 200
    assert "request body not received within" in limited.log()
    no_asgi_errors(limited)


def test_a_kept_alive_connection_is_closed_when_idle_and_a_slow_second_request_too(limited):
    # A complete request, answered; the connection then idles and is closed by the keep-alive timeout (1 s).
    got, took = raw_exchange(limited.port, b"GET /api/health HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n")
    assert got.startswith(b"HTTP/1.1 200 ") and took < 1 + 3, (got[:100], took)
    # A complete request, then the next one at a byte a quarter second: 408 within the header timeout.
    got, took = raw_exchange(limited.port, b"GET /api/health HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\nGET /api/h", drip=b"e")
    assert got.startswith(b"HTTP/1.1 200 ") and b"HTTP/1.1 408 " in got, got
    assert took < HEADER_TIMEOUT + 3, took


def test_connections_past_the_cap_get_503_until_some_close(limited):
    """Past the cap a request gets 503 with Retry-After, but the health check is answered; the idle
    connections holding the slots are closed by the timeout of a first request head (here the header
    timeout, shorter than --idle-timeout) and free them."""
    idle = []
    try:
        for _ in range(MAX_CONNECTIONS):
            s = socket.create_connection(("127.0.0.1", limited.port), timeout=5)
            s.sendall(b"GET /api/health HTTP/1.1\r\n")  # incomplete: held until the header timeout
            idle.append(s)
        time.sleep(0.3)
        r = get(limited.url + "/api/models", timeout=5)
        assert r.status_code == 503 and r.headers["retry-after"].isdigit(), r.status_code
        assert get(limited.url + "/api/health", timeout=5).status_code == 200
        # The header timeout frees them.
        assert wait_for(lambda: get(limited.url + "/api/models", timeout=5).status_code == 200, HEADER_TIMEOUT + 5,
                        interval=0.2)
    finally:
        for s in idle:
            s.close()
    assert limited.health() == 200


def test_bare_websockets_count_against_the_session_limit(limited):
    """Websockets that never become sessions (no camera report) hold a place from the moment they
    open; past the explorer's limit the next one is refused with 503 before it reaches Viser."""
    bare = [ws_open(limited.ws_url()) for _ in range(MAX_WEBSOCKETS)]
    try:
        info = get(limited.url + "/api/sessions").json()
        assert info["websockets"] == MAX_WEBSOCKETS and info["websockets_max"] == MAX_WEBSOCKETS, info
        assert info["open"] == 0, info  # none of them is a session
        t0 = time.monotonic()
        assert refused_status(limited.ws_url()) == 503
        assert time.monotonic() - t0 < 5
        assert get(limited.url + "/api/sessions").json()["websockets_refused"] >= 1
        bare.pop().close()  # one leaves: the next gets in
        assert wait_for(lambda: get(limited.url + "/api/sessions").json()["websockets"] < MAX_WEBSOCKETS, 10,
                        interval=0.1)
        bare.append(ws_open(limited.ws_url()))
    finally:
        for ws in bare:
            ws.close()
    assert wait_for(lambda: not get(limited.url + "/api/sessions").json()["websockets"], 10, interval=0.1)
    # A real session still gets in afterwards.
    with WireClient.connect(limited.url) as c:
        assert c.markdown("dims: t=")
    assert limited.health() == 200


def test_a_foreign_host_is_refused_on_http_and_websocket(limited):
    for host in ("evil.example", f"evil.example:{limited.port}", "127.0.0.1.nip.io", "192.0.2.7", "[2001:db8::1]",
                 "localhost.evil.example"):
        r = get(limited.url + "/api/health", headers={"Host": host})
        assert r.status_code == 403, (host, r.status_code)
        assert "--allow-host" in r.json()["detail"]
        r = get(limited.url + "/", headers={"Host": host})
        assert r.status_code == 403 and "DNS rebinding" in r.text, host
        assert refused_status(limited.ws_url(), host=host) == 403, host
    for host in (f"localhost:{limited.port}", f"127.0.0.1:{limited.port}", f"[::1]:{limited.port}", "localhost",
                 f"LOCALHOST:{limited.port}", f"127.0.0.2:{limited.port}"):
        assert get(limited.url + "/api/health", headers={"Host": host}).status_code == 200, host
    ws = ws_open(limited.ws_url(), host=f"localhost:{limited.port}")
    ws.close()
    assert limited.health() == 200


def test_a_websocket_from_a_foreign_origin_is_refused(limited):
    own = f"http://127.0.0.1:{limited.port}"
    for origin in ("http://evil.example", f"http://localhost:{limited.port}", f"https://127.0.0.1:{limited.port}",
                   "http://127.0.0.1", "null", f"http://127.0.0.1:{limited.port + 1}"):
        assert refused_status(limited.ws_url(), origin=origin) == 403, origin
    for origin in (own, "https://class.example", None):  # its own page, an --allow-origin, no Origin (a script)
        ws = ws_open(limited.ws_url(), origin=origin)
        ws.close()
    # Its own origin under another loopback name.
    ws = ws_open(limited.ws_url(), host=f"localhost:{limited.port}", origin=f"http://localhost:{limited.port}")
    ws.close()
    assert limited.health() == 200


def test_a_client_that_vanishes_mid_stream_leaves_no_error_in_the_log(limited):
    """The relay's sends to a browser that has gone (reset mid-animation, or while the relay still
    connects to Viser) are not errors: nothing about them in the log, and the place is freed."""
    for _ in range(2):
        c = WireClient.connect(limited.url)
        c.click("Play Δq/Δu")
        time.sleep(0.5)
        c.pause_reading()
        time.sleep(1.0)
        c.abort()
    for _ in range(3):  # gone before the handshake finished
        s = socket.create_connection(("127.0.0.1", limited.port), timeout=5)
        s.sendall(b"GET / HTTP/1.1\r\nHost: 127.0.0.1\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
                  b"Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n"
                  b"Sec-WebSocket-Protocol: " + SUBPROTOCOL.encode() + b"\r\n\r\n")
        s.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, b"\x01\x00\x00\x00\x00\x00\x00\x00")
        s.close()
    assert wait_for(lambda: not get(limited.url + "/api/sessions").json()["websockets"], 15, interval=0.2)
    time.sleep(0.5)
    no_asgi_errors(limited)
    assert limited.health() == 200


def test_the_relay_returns_quietly_when_the_browser_is_gone_at_its_first_send():
    """The ASGI application itself, driven by hand: the browser never speaks and has gone by the
    time Viser's first frame is relayed (uvicorn raises ClientDisconnected on send).  The relay used
    to close the websocket afterwards and raise Starlette's WebSocketDisconnected out of the
    application, which uvicorn logs as "Exception in ASGI application"."""
    import asyncio

    import viser
    from fastapi import FastAPI
    from uvicorn.protocols.utils import ClientDisconnected

    from grasp_explorer.frontend.app import Explorer
    from grasp_explorer.frontend.web import mount_explorer

    exp = Explorer()
    app = FastAPI()
    mount_explorer(app, exp)
    exp.server.scene.add_frame("/replayed")  # a persistent message: Viser sends it to a new client at once
    sent: list[str] = []

    async def receive():
        if not sent:
            return {"type": "websocket.connect"}
        await asyncio.Event().wait()  # silent: it is gone

    async def send(message):
        sent.append(message["type"])
        if message["type"] == "websocket.send":
            raise ClientDisconnected()

    protocol = f"viser-v{viser.__version__}"
    scope = {"type": "websocket", "asgi": {"version": "3.0", "spec_version": "2.4"}, "scheme": "ws",
             "http_version": "1.1", "path": "/", "raw_path": b"/", "root_path": "", "query_string": b"",
             "client": ("127.0.0.1", 5), "server": ("127.0.0.1", 1), "subprotocols": [protocol],
             "headers": [(b"host", b"127.0.0.1:1"), (b"sec-websocket-protocol", protocol.encode())],
             "extensions": {"websocket.http.response": {}}, "state": {}}
    outcome: list = []

    def drive() -> None:  # in a thread of its own: Playwright's sync API may hold this thread's event loop
        try:
            asyncio.run(asyncio.wait_for(app(scope, receive, send), 20))  # returns, raises nothing
            outcome.append(None)
        except BaseException as exc:  # noqa: BLE001 - reported below
            outcome.append(exc)

    try:
        runner = threading.Thread(target=drive)
        runner.start()
        runner.join(30)
        assert outcome == [None], outcome
        assert sent[:2] == ["websocket.accept", "websocket.send"], sent
        assert exp.connections.open == 0
    finally:
        exp.stop()


# ============================================================================ the token
@pytest.fixture(scope="module")
def network(tmp_path_factory):
    """Listening on every interface, no --token: a random one, printed."""
    log = tmp_path_factory.mktemp("network") / "server.log"
    with ServerProcess(host="0.0.0.0", log=log) as srv:
        yield srv
        no_asgi_errors(srv)


def test_beyond_loopback_a_random_token_is_printed_and_required(network):
    token = network.token
    assert len(token) >= 24
    assert f"http://127.0.0.1:{network.port}/?token={token}" in network.log()
    assert get(network.url + "/api/health").status_code == 200  # open: the health check
    r = get(network.url + "/api/models")
    assert r.status_code == 401 and "token" in r.json()["detail"] and "bearer" in r.headers["www-authenticate"].lower()
    r = get(network.url + "/")
    assert r.status_code == 401 and "?token=" in r.text
    for path in ("/docs", "/openapi.json", "/api/sessions", "/api/health/", "/api/models/bicchi_7_1_simple_gripper"):
        assert get(network.url + path).status_code == 401, path
    r = httpx.post(network.url + "/api/validate", json={"model": {}}, timeout=10, trust_env=False)
    assert r.status_code == 401
    # A wrong token: 403, however it is given.
    assert get(network.url + "/api/models", headers={"Authorization": "Bearer not-the-token"}).status_code == 403
    assert get(network.url + "/", headers={"Cookie": f"grasp_explorer_token_{network.port}={'x' * 30}"}).status_code == 403
    assert get(network.url + "/?token=wrong-token").status_code == 403
    assert refused_status(network.ws_url()) == 401


def test_the_token_as_bearer_cookie_or_query(network):
    token = network.token
    bearer = {"Authorization": f"Bearer {token}"}
    r = get(network.url + "/api/models", headers=bearer)
    assert r.status_code == 200 and len(r.json()) >= 1
    r = httpx.post(network.url + "/api/validate", json={"model": {}}, headers=bearer, timeout=10, trust_env=False)
    assert r.status_code == 200
    assert get(network.url + "/api/models?token=" + token).status_code == 200  # a query parameter on the API
    # The printed URL: a cookie, and a redirect to the same address without the token.
    r = get(f"{network.url}/?token={token}&darkMode=1")
    assert r.status_code == 302 and r.headers["location"] == "/?darkMode=1", r.headers
    cookie = r.headers["set-cookie"]
    name = f"grasp_explorer_token_{network.port}"
    assert cookie.startswith(f"{name}={token};") and "HttpOnly" in cookie and "SameSite=Strict" in cookie, cookie
    assert r.headers["cache-control"] == "no-store"
    with httpx.Client(trust_env=False, follow_redirects=True, timeout=10) as c:
        page = c.get(f"{network.url}/?token={token}")
        assert page.status_code == 200 and "<html" in page.text.lower() and str(page.url).endswith(":%d/" % network.port)
        assert c.get(network.url + "/api/models").status_code == 200  # the cookie alone
    # The websocket with the cookie (a browser sends it), the bearer header (a script), or the query.
    for kw in ({"headers": {"Cookie": f"{name}={token}"}}, {"headers": bearer}):
        ws_open(network.ws_url(), **kw).close()
    ws_open(network.ws_url(f"/?token={token}")).close()
    assert network.health() == 200


def test_beyond_loopback_the_machine_is_served_under_its_names_and_nothing_else(network):
    token = network.token
    names = [socket.gethostname()] + ([primary_address()] if primary_address() else [])
    for name in names:
        host = f"{name}:{network.port}"
        assert get(network.url + "/api/models", headers={"Host": host}).status_code == 401, host
        assert get(network.url + "/api/models", headers={"Host": host, "Authorization": f"Bearer {token}"}
                   ).status_code == 200, host
        ws = ws_open(network.ws_url(), host=host, origin=f"http://{host}", headers={"Authorization": f"Bearer {token}"})
        ws.close()
    r = get(network.url + "/api/models", headers={"Host": "evil.example", "Authorization": f"Bearer {token}"})
    assert r.status_code == 403
    addr = primary_address()
    if addr is not None:  # reached over the machine's own non-loopback interface, as another machine would
        base = f"http://{addr}:{network.port}"
        assert get(base + "/api/health").status_code == 200
        assert get(base + "/api/models").status_code == 401
        assert get(base + "/api/models", headers={"Authorization": f"Bearer {token}"}).status_code == 200


def test_the_explorer_opens_from_the_printed_url_in_a_browser(browser, network):
    token = network.token
    context = browser.new_context(viewport={"width": 1400, "height": 900})
    try:
        page = context.new_page()
        page.goto(f"{network.url}/?token={token}")
        wait_connected(page)
        page.get_by_text("dims: t=").first.wait_for(timeout=wait_ms(30_000))
        assert "token" not in page.url
        cookies = {c["name"]: c for c in context.cookies()}
        c = cookies[f"grasp_explorer_token_{network.port}"]
        assert c["httpOnly"] and c["sameSite"] == "Strict" and c["value"] == token
        # A reload needs no token in the URL.
        page.reload()
        page.get_by_text("dims: t=").first.wait_for(timeout=wait_ms(30_000))
        page.close()
    finally:
        context.close()
    # Another browser without the cookie is turned away.
    context = browser.new_context()
    try:
        page = context.new_page()
        r = page.goto(network.url + "/")
        assert r.status == 401 and "token" in page.content()
    finally:
        context.close()


def test_the_printed_url_works_as_a_link_on_another_site(browser, network):
    """A SameSite=Strict cookie is not sent on the redirect of a navigation that started on another
    site (the URL posted on a course page): that visit gets a page that moves on by itself."""
    token = network.token
    context = browser.new_context(viewport={"width": 1400, "height": 900})
    try:
        page = context.new_page()
        page.route("http://course.example/", lambda route: route.fulfill(
            status=200, content_type="text/html", body=f'<a id="go" href="{network.url}/?token={token}">explorer</a>'))
        page.goto("http://course.example/")
        page.click("#go")
        wait_connected(page)
        page.get_by_text("dims: t=").first.wait_for(timeout=wait_ms(30_000))
        assert page.url == f"{network.url}/"
    finally:
        context.close()
    assert re.search(r'"GET /\?token=\S+ HTTP/1.1" 200', network.log())  # the page that moves on, not a 302


def test_a_given_token_is_required_on_loopback_too(tmp_path):
    token = "a-class-token-2024"
    with ServerProcess("--token", token, log=tmp_path / "server.log") as srv:
        assert get(srv.url + "/api/models").status_code == 401
        assert get(srv.url + "/api/models", headers={"Authorization": f"Bearer {token}"}).status_code == 200
        assert f"?token={token}" in srv.log() and srv.health() == 200
    with ServerProcess(env={"GRASP_EXPLORER_TOKEN": token}, log=tmp_path / "env.log") as srv:
        assert get(srv.url + "/api/models").status_code == 401
        assert get(srv.url + "/api/models", headers={"Authorization": f"Bearer {token}"}).status_code == 200
    # A token too short to be one, or with characters that cannot travel in a URL or cookie.
    for bad in ("short", "has space in it", "semi;colon;token"):
        argv = ([EXE] if EXE else [sys.executable, "-m", "grasp_explorer.cli"]) + ["serve", "--token", bad]
        out = subprocess.run(argv, capture_output=True, text=True, timeout=60, cwd=ROOT)
        assert out.returncode == 2 and "--token" in out.stderr, (bad, out.stderr)


def test_loopback_without_a_token_needs_none(limited):
    assert get(limited.url + "/api/models").status_code == 200
    assert "?token=" not in limited.log()


# ============================================================================ Viser's port
def test_viser_s_internal_port_refuses_all_but_the_relay():
    from grasp_explorer.frontend.app import RELAY_HEADER, Explorer, ExplorerSettings

    exp = Explorer(ExplorerSettings(max_frame_bytes=1 << 20))
    try:
        url = f"ws://127.0.0.1:{exp.port}"
        t0 = time.monotonic()
        assert refused_status(url) == 403
        assert refused_status(url, headers={RELAY_HEADER: "a guess"}) == 403
        assert get(f"http://127.0.0.1:{exp.port}/").status_code == 403  # not even the page
        assert time.monotonic() - t0 < 10
        # The relay's secret gets in; frames past the relay's limit close the connection (1009).
        ws = ws_open(url, headers={RELAY_HEADER: exp.relay_secret})
        ws.send(encode_message(camera_message()))
        ws.recv(timeout=10)
        ws.send(b"\x00" * ((1 << 20) + 1))
        with pytest.raises(websockets.ConnectionClosed) as closed:
            for _ in range(1000):
                ws.recv(timeout=10)
        assert closed.value.rcvd is not None and closed.value.rcvd.code == 1009, closed.value
    finally:
        exp.stop()


def test_viser_s_own_port_takes_the_token_and_the_host_rules(tmp_path):
    vport = free_port()
    with ServerProcess(host="0.0.0.0", viser_port=vport, log=tmp_path / "server.log") as srv:
        token = srv.token
        base = f"http://127.0.0.1:{vport}"
        assert f"Viser's own server: http://127.0.0.1:{vport}/?token={token}" in srv.log()
        assert get(base + "/").status_code == 401
        assert refused_status(f"ws://127.0.0.1:{vport}") == 401
        r = get(f"{base}/?token={token}")
        assert r.status_code == 302 and r.headers["location"] == "/" and "HttpOnly" in r.headers["set-cookie"]
        cookie = {"Cookie": f"grasp_explorer_token_{srv.port}={token}"}
        r = get(base + "/", headers=cookie)
        assert r.status_code == 200 and "<html" in r.text.lower()
        assert get(base + "/", headers={**cookie, "Host": "evil.example"}).status_code == 403
        assert refused_status(f"ws://127.0.0.1:{vport}", headers=cookie, origin="http://evil.example") == 403
        ws = ws_open(f"ws://127.0.0.1:{vport}", headers=cookie, origin=f"http://127.0.0.1:{vport}")
        ws.send(encode_message(camera_message()))
        ws.recv(timeout=10)
        ws.close()
        assert srv.health() == 200
        no_asgi_errors(srv)


# ============================================================================ unit checks of the rules
def test_host_and_origin_rules():
    from grasp_explorer.guard import Access, split_host

    assert split_host("LocalHost:8000") == ("localhost", 8000)
    assert split_host("[::1]:80") == ("::1", 80)
    assert split_host("::1") == (None, None) and split_host("a/b") == (None, None) and split_host("x:y") == (None, None)
    a = Access(allow_hosts=("class.example", "*.lab.example", "pinned.example:9000"))
    for ok in ("localhost", "127.0.0.1:1", "[::1]:8000", "class.example:8000", "pc1.lab.example", "pinned.example:9000"):
        assert a.host_allowed(ok), ok
    for bad in ("lab.example", "evil.example", "pinned.example:9001", "class.example.evil.example", "", "[::2]:80"):
        assert not a.host_allowed(bad), bad
    assert Access(allow_hosts=("*",)).host_allowed("anything.example")
    assert a.origin_allowed("http://localhost:8000", "localhost:8000")
    assert a.origin_allowed("http://localhost", "localhost:80")
    assert not a.origin_allowed("http://localhost:8000", "127.0.0.1:8000")
    assert a.origin_allowed("https://x.example", "x.example", secure=True)
    assert not a.origin_allowed("http://x.example", "x.example", secure=True)
    assert Access(allow_origins=("https://class.example",)).origin_allowed("https://class.example:443", "h:1")
    with pytest.raises(ValueError):
        Access(token="short")


def test_the_token_visit_redirects_only_to_this_server():
    from grasp_explorer.guard import Access

    a = Access(token="abcdefgh12")
    host = [("host", "127.0.0.1:8000")]
    for path, location in (("/", "/"), ("//evil.example/x", "/evil.example/x"), ("/\\evil.example", "/evil.example"),
                           ("/a\r\nSet-Cookie: x=1", "/a%0D%0ASet-Cookie:%20x=1")):
        r = a.check(path, "token=abcdefgh12", host)
        assert r.status == 302 and dict(r.headers)["location"] == location, (path, r)
    # Followed from another site's page: a page that moves on (Strict cookies are not sent on that redirect).
    r = a.check("/", "token=abcdefgh12", host + [("sec-fetch-site", "cross-site")])
    assert r.status == 200 and b'http-equiv="refresh"' in r.body and "set-cookie" in dict(r.headers)
    # The API takes the query token as it is, without a cookie; a CORS preflight needs none.
    assert a.check("/api/models", "token=abcdefgh12", host) is None
    assert a.check("/api/decompose", "", host + [("access-control-request-method", "POST")], method="OPTIONS") is None
    assert a.check("/api/decompose", "", host, method="OPTIONS").status == 401
    assert a.check("/", "", host + [("host", "127.0.0.1:8000")]).status == 400  # two Host headers


def test_the_cli_flags_reach_the_options():
    from grasp_explorer.cli import _parser, serve_options

    args = _parser().parse_args(["serve", "--allow-host", "a.example", "--allow-host", "b.example",
                                 "--allow-origin", "https://c.example", "--token", "abcdefgh12",
                                 "--header-timeout", "3", "--body-timeout", "4", "--keep-alive-timeout", "2",
                                 "--max-connections", "50", "--max-header-bytes", "8192"])
    o = serve_options(args)
    assert o.allow_hosts == ("a.example", "b.example") and o.allow_origins == ("https://c.example",)
    assert o.token == "abcdefgh12" and (o.header_timeout, o.body_timeout, o.keep_alive_timeout) == (3, 4, 2)
    cfg = o.uvicorn_config()
    assert cfg["http"].SLOTS.limit == 50 and cfg["h11_max_incomplete_event_size"] == 8192
    assert cfg["timeout_keep_alive"] == 2 and cfg["http"].HEADER_TIMEOUT == 3 and cfg["http"].BODY_TIMEOUT == 4
    access = o.access()
    assert access.token == "abcdefgh12" and {"a.example", "b.example"} <= set(access.allow_hosts)
    default = serve_options(_parser().parse_args(["serve"]))
    assert default.token is None and not default.needs_token and default.access().token is None
    assert default.uvicorn_config()["http"].SLOTS.limit == 64 + 8 + 128
    wide = serve_options(_parser().parse_args(["serve", "--host", "0.0.0.0"])).with_token()
    assert wide.token and wide.access().token == wide.token
    with pytest.raises(SystemExit):
        _parser().parse_args(["serve", "--header-timeout", "0"])
    # The API's compute limits reach ApiSettings; unset, they are ApiSettings' defaults.
    from grasp_explorer.api import ApiSettings

    api = serve_options(_parser().parse_args(["serve", "--deadline", "3.5", "--max-heavy", "3", "--workers", "1",
                                              "--max-response-bytes", "4096"])).api_settings()
    assert (api.deadline_seconds, api.max_heavy, api.worker_processes, api.max_response_bytes) == (3.5, 3, 1, 4096)
    plain = default.api_settings()
    assert (plain.deadline_seconds, plain.max_heavy, plain.worker_processes, plain.max_response_bytes) == (
        ApiSettings().deadline_seconds, ApiSettings().max_heavy, ApiSettings().worker_processes,
        ApiSettings().max_response_bytes)
