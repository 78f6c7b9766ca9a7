"""Every way in is bounded (issue 22): idle connections and websockets lose their slots, one client
address cannot take every slot, the health check is answered when all are taken, a request head is
bounded however it arrives, and the IPv6 Host names a server lists as served are served.

The server is ``grasp-explorer serve`` in a subprocess (:class:`test_access.ServerProcess`) with small
limits and short idle timeouts (scaled by the wait factor: they are waits, not what is asserted).
Other clients are simulated by binding client sockets to other loopback addresses (127.0.0.2,
127.0.0.3, ...: on Linux all of 127/8 is this machine's).  Every wait is on a condition, bounded by
:func:`support.wait_s`.
"""

from __future__ import annotations

import socket
import time
from typing import Optional

import httpx
import pytest
import websockets
from viser import _messages as M
from websockets.exceptions import InvalidStatus
from websockets.sync.client import connect as ws_connect

from support import LiveServer, ServerProcess, free_port, no_asgi_errors, wait_for, wait_s
from support.viser_wire import SUBPROTOCOL, WireClient, encode_message

pytestmark = pytest.mark.slow  # a grasp-explorer serve subprocess, floods and idle timeouts

#: The server's limits: 80 connections, 20 per address (a quarter: given, as on loopback ``serve`` sets no
#: per-address cap of its own); 40 sessions, so 45 websockets, 12 per address (a quarter, rounded up).
MAX_CONNECTIONS = 80
CONNECTIONS_PER_ADDRESS = 20
MAX_SESSIONS = 40
MAX_WEBSOCKETS = 45
WEBSOCKETS_PER_ADDRESS = 12
#: Idle timeouts of the server (seconds, before scaling): a first request head, a websocket's first message.
IDLE_TIMEOUT = 2.0
WS_IDLE_TIMEOUT = 2.0
#: An IPv6 address given to --allow-host bare, as served_names lists this machine's addresses.
ALLOWED_V6 = "fd00::9"


@pytest.fixture(scope="module")
def slots(tmp_path_factory):
    log = tmp_path_factory.mktemp("slots") / "server.log"
    vport = free_port()
    with ServerProcess("--max-connections", str(MAX_CONNECTIONS), "--max-sessions", str(MAX_SESSIONS),
                       "--per-address-share", "0.25",
                       "--idle-timeout", f"{wait_s(IDLE_TIMEOUT):g}",
                       "--ws-idle-timeout", f"{wait_s(WS_IDLE_TIMEOUT):g}",
                       "--keep-alive-timeout", f"{wait_s(60):g}", "--allow-host", ALLOWED_V6,
                       viser_port=vport, log=log) as srv:
        yield srv
        no_asgi_errors(srv)


# ----------------------------------------------------------------------------- clients
def client(source: str = "127.0.0.1", **kw) -> httpx.Client:
    """An HTTP client whose connections come from ``source`` (no proxy)."""
    return httpx.Client(transport=httpx.HTTPTransport(local_address=source), trust_env=False,
                        timeout=kw.pop("timeout", 10), **kw)


def fetch(srv: ServerProcess, path: str, source: str = "127.0.0.1", **kw) -> httpx.Response:
    with client(source) as c:
        return c.get(srv.url + path, **kw)


def half_open(port: int, source: str) -> socket.socket:
    """A connection from ``source`` that sends half a request line, and no more."""
    s = socket.create_connection(("127.0.0.1", port), timeout=10, source_address=(source, 0))
    s.sendall(b"GET /api/hea")
    return s


def kept_alive(port: int, source: str) -> socket.socket:
    """A connection from ``source`` that made one complete request (answered 200) and stays open."""
    s = hold(port, source)
    assert s is not None, f"no slot for {source}"
    return s


def hold(port: int, source: str) -> Optional[socket.socket]:
    """A connection from ``source`` that made one complete request and holds its slot (kept alive); None
    if it had none (the request answered 503, or answered and closed: the reserve)."""
    s = socket.create_connection(("127.0.0.1", port), timeout=10, source_address=(source, 0))
    s.sendall(f"GET /api/health HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\n\r\n".encode())
    got = b""
    while b"\r\n\r\n" not in got:
        data = s.recv(65536)
        assert data, got
        got += data
    head, _, body = got.partition(b"\r\n\r\n")
    fields = dict(line.lower().split(b": ", 1) for line in head.split(b"\r\n")[1:])
    while len(body) < int(fields[b"content-length"]):
        data = s.recv(65536)
        assert data, got
        body += data
    if not head.startswith(b"HTTP/1.1 200 ") or fields.get(b"connection") == b"close":
        s.close()
        return None
    return s


def slots_of(srv: ServerProcess, source: str) -> int:
    """How many connections ``source`` can hold now (at most its share plus one are tried)."""
    held: list[socket.socket] = []
    try:
        while len(held) <= CONNECTIONS_PER_ADDRESS:
            s = hold(srv.port, source)
            if s is None:
                break
            held.append(s)
        return len(held)
    finally:
        close_all(held)


def closed_by_server(s: socket.socket, timeout: float) -> Optional[bytes]:
    """What the server sent before closing ``s`` (None: still open after ``timeout`` seconds)."""
    deadline = time.monotonic() + timeout
    got = b""
    while time.monotonic() < deadline:
        s.settimeout(max(0.01, min(0.5, deadline - time.monotonic())))
        try:
            data = s.recv(65536)
        except socket.timeout:
            continue
        except OSError:
            return got
        if not data:
            return got
        got += data
    return None


def ws_from(port: int, source: str = "127.0.0.1", *, speak: bool = False):
    """A websocket (Viser's subprotocol) to ``port`` from ``source``; with ``speak``, it sends a first
    message (a GUI update of no element, which Viser ignores: a tab's handshake without a session)."""
    sock = socket.create_connection(("127.0.0.1", port), timeout=10, source_address=(source, 0))
    try:
        ws = ws_connect(f"ws://127.0.0.1:{port}/", sock=sock, subprotocols=[SUBPROTOCOL], open_timeout=10,
                        close_timeout=2, proxy=None, max_size=50 << 20, compression=None)
    except BaseException:
        sock.close()
        raise
    if speak:
        ws.send(encode_message(M.GuiUpdateMessage("no-such-element", {})))
    return ws


def ws_refusal(port: int, source: str) -> InvalidStatus:
    """The refusal of a websocket from ``source`` (fails if it is accepted)."""
    try:
        ws = ws_from(port, source)
    except InvalidStatus as exc:
        return exc
    ws.close()
    raise AssertionError(f"a websocket from {source} to port {port} was accepted")


def close_code(ws, timeout: float) -> Optional[int]:
    """The close code the server closed ``ws`` with (None: still open after ``timeout`` seconds)."""
    deadline = time.monotonic() + timeout
    while True:
        left = deadline - time.monotonic()
        if left <= 0:
            return None
        try:
            ws.recv(timeout=min(left, 1.0))  # Viser's scene replay, then nothing
        except TimeoutError:
            continue
        except websockets.ConnectionClosed as exc:
            return exc.rcvd.code if exc.rcvd is not None else -1


def websockets_open(srv: ServerProcess) -> int:
    return fetch(srv, "/api/sessions").json()["websockets"]


def close_all(items) -> None:
    for item in items:
        try:
            item.close()
        except Exception:  # noqa: BLE001 - already gone
            pass


def wait_websockets(srv: ServerProcess, count: int, timeout: float = 20) -> None:
    assert wait_for(lambda: websockets_open(srv) == count, timeout, interval=0.1), fetch(srv, "/api/sessions").json()


# ----------------------------------------------------------------------------- HTTP connections
def test_a_half_open_flood_leaves_health_answered_and_its_slots_expire(slots):
    """More half-open connections than the limit (the probe: half a request line each, 205 of them for
    200 slots made every health check 503): the health check is still answered, other requests get 503
    with Retry-After while every slot is held, and the flood is closed after the idle timeout, its
    slots back."""
    sources = [f"127.0.0.{i}" for i in range(2, 7)]  # 5 x 20 = 100 > 80 slots
    for attempt in range(3):  # a round whose answers came after the flood's first slots expired proves nothing
        flood: list[socket.socket] = []
        try:
            t0 = time.monotonic()
            for source in sources:
                flood += [half_open(slots.port, source) for _ in range(CONNECTIONS_PER_ADDRESS)]
            flood += [half_open(slots.port, "127.0.0.1") for _ in range(40)]  # past its share and the reserve
            health = [fetch(slots, "/api/health", source) for source in ("127.0.0.1", "127.0.0.7", "127.0.0.2")]
            busy = fetch(slots, "/api/models", "127.0.0.7")
            in_place = time.monotonic() - t0 < 0.8 * wait_s(IDLE_TIMEOUT)
            assert [r.status_code for r in health] == [200, 200, 200], [(r.status_code, r.text) for r in health]
            assert health[0].json()["status"] == "ok"
            if not in_place:
                continue
            assert busy.status_code == 503, (busy.status_code, busy.text)
            assert busy.headers["retry-after"].isdigit() and "GET /api/health" in busy.json()["detail"]
            # The idle timeout closes the flood (408: each had sent part of a request), and frees its slots.
            answers = [closed_by_server(s, wait_s(IDLE_TIMEOUT + 10)) for s in flood]
            assert all(a is not None for a in answers), "a half-open connection was not closed"
            assert sum(a.startswith(b"HTTP/1.1 408 ") for a in answers) >= MAX_CONNECTIONS, answers[:3]
            assert all(a.startswith((b"HTTP/1.1 408 ", b"HTTP/1.1 503 ")) for a in answers), {a[:20] for a in answers}
            break
        finally:
            close_all(flood)
    else:
        pytest.fail(f"three rounds took longer than the idle timeout ({wait_s(IDLE_TIMEOUT):g} s) to open the "
                    "flood and ask: raise $GRASP_EXPLORER_TEST_WAIT_FACTOR")
    for source in ("127.0.0.7", "127.0.0.2", "127.0.0.1"):
        r = fetch(slots, "/api/models", source)
        assert r.status_code == 200, (source, r.status_code, r.text)
    assert wait_for(lambda: slots_of(slots, "127.0.0.2") == CONNECTIONS_PER_ADDRESS, 10, interval=0.2)
    assert "request headers not received within" in slots.log()


def test_one_address_cannot_take_every_connection_slot(slots):
    held = [kept_alive(slots.port, "127.0.0.2") for _ in range(CONNECTIONS_PER_ADDRESS)]
    try:
        r = fetch(slots, "/api/models", "127.0.0.2")
        assert r.status_code == 503 and r.headers["retry-after"].isdigit(), (r.status_code, r.headers)
        assert fetch(slots, "/api/health", "127.0.0.2").status_code == 200  # the health check all the same
        r = fetch(slots, "/", "127.0.0.2")
        assert r.status_code == 503 and "try again" in r.text
        refused = ws_refusal(slots.port, "127.0.0.2")  # no websocket past the cap either
        assert refused.response.status_code == 503
        for source in ("127.0.0.3", "127.0.0.1"):  # the others are served
            assert fetch(slots, "/api/models", source).status_code == 200, source
        ws = ws_from(slots.port, "127.0.0.3")
        ws.close()
    finally:
        close_all(held)
    assert wait_for(lambda: slots_of(slots, "127.0.0.2") == CONNECTIONS_PER_ADDRESS, 10, interval=0.2)


def test_one_address_cannot_take_every_websocket_place(slots):
    """Through the relay and on Viser's own port alike: a quarter of the explorer's places (12 of 45)
    per address; the 13th gets 503 with Retry-After, another address gets in."""
    wait_websockets(slots, 0)
    opened = []
    try:
        opened += [ws_from(slots.port, "127.0.0.2", speak=True) for _ in range(WEBSOCKETS_PER_ADDRESS)]
        refused = ws_refusal(slots.port, "127.0.0.2")
        assert refused.response.status_code == 503 and refused.response.headers["Retry-After"].isdigit()
        assert b"from your address" in refused.response.body
        assert ws_refusal(slots.viser_port, "127.0.0.2").response.status_code == 503  # one budget for both ports
        opened.append(ws_from(slots.port, "127.0.0.3", speak=True))
        opened += [ws_from(slots.viser_port, "127.0.0.4", speak=True) for _ in range(WEBSOCKETS_PER_ADDRESS)]
        assert ws_refusal(slots.viser_port, "127.0.0.4").response.status_code == 503
        opened.append(ws_from(slots.viser_port, "127.0.0.5", speak=True))
        info = fetch(slots, "/api/sessions").json()
        assert info["websockets"] == 2 * WEBSOCKETS_PER_ADDRESS + 2 and info["websockets_max"] == MAX_WEBSOCKETS, info
        assert info["open"] == 0, info  # none is a session: they spoke, but sent no camera report
        # Having spoken, they are not closed as idle: still open past the idle timeout.
        time.sleep(wait_s(WS_IDLE_TIMEOUT) + 0.5)
        assert websockets_open(slots) == 2 * WEBSOCKETS_PER_ADDRESS + 2
        for ws in (opened[0], opened[-1]):  # through the relay, and on Viser's own port
            assert ws.ping().wait(timeout=wait_s(5))
    finally:
        close_all(opened)
    wait_websockets(slots, 0)
    # The websockets through the main port held connection slots too, and have given them back.
    assert wait_for(lambda: slots_of(slots, "127.0.0.2") == CONNECTIONS_PER_ADDRESS, 10, interval=0.2)


# ----------------------------------------------------------------------------- websockets
def test_idle_websockets_are_closed_and_a_new_tab_gets_in(slots):
    """More websockets than the explorer takes, through the main port from four addresses, none ever
    sending a message (the probe: 72 made every new tab 503 for 90 s): the health check is answered
    meanwhile; after the idle timeout they are closed (1008) and a new tab gets its session.  Idle
    websockets on Viser's own port are closed the same way; one that has spoken stays."""
    wait_websockets(slots, 0)
    idle, spoken = [], []
    try:
        spoken.append(ws_from(slots.viser_port, "127.0.0.6", speak=True))
        idle += [ws_from(slots.viser_port, "127.0.0.6") for _ in range(3)]
        refused = 0
        for source in ("127.0.0.2", "127.0.0.3", "127.0.0.4", "127.0.0.5"):
            for _ in range(WEBSOCKETS_PER_ADDRESS):
                try:
                    idle.append(ws_from(slots.port, source))
                except InvalidStatus as exc:  # the explorer is full (45 places)
                    assert exc.response.status_code == 503
                    refused += 1
        assert len(idle) + refused == 4 * WEBSOCKETS_PER_ADDRESS + 3 and len(idle) >= 4
        assert fetch(slots, "/api/health").status_code == 200
        codes = [close_code(ws, wait_s(WS_IDLE_TIMEOUT + 15)) for ws in idle]
        assert codes == [1008] * len(idle), codes
        # A new tab: its websocket, its first message (the camera report) and its session.
        with WireClient.connect(slots.url, name="newcomer") as tab:
            assert tab.markdown("dims: t=")
            assert close_code(spoken[0], 0.2) is None  # the one that spoke on Viser's port is still open
    finally:
        close_all(idle + spoken)
    wait_websockets(slots, 0)
    assert slots.health() == 200


# ----------------------------------------------------------------------------- the head size
def test_a_large_head_is_refused_however_it_arrives(slots):
    head = b"GET /api/health HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Big: " + b"a" * 100_000 + b"\r\n\r\n"
    for pieces in (len(head), 4096):  # in one piece (the probe got a 200), and in 4 KiB pieces
        s = socket.create_connection(("127.0.0.1", slots.port), timeout=10)
        try:
            try:
                for at in range(0, len(head), pieces):
                    s.sendall(head[at:at + pieces])
            except OSError:  # the server stopped reading: its answer is what counts
                pass
            got = closed_by_server(s, wait_s(10))
        finally:
            s.close()
        assert got is not None and got.startswith(b"HTTP/1.1 431 "), (pieces, got and got[:200])
        assert b"larger than 16384 bytes" in got
    # A head just under the limit is served; a connection after the refusals too.
    ok = b"GET /api/health HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Big: " + b"a" * 15_000 + b"\r\nConnection: close\r\n\r\n"
    s = socket.create_connection(("127.0.0.1", slots.port), timeout=10)
    try:
        s.sendall(ok)
        got = closed_by_server(s, wait_s(10))
    finally:
        s.close()
    assert got is not None and got.startswith(b"HTTP/1.1 200 "), got and got[:200]
    assert "request head larger than 16384 bytes: 431" in slots.log()


# ----------------------------------------------------------------------------- IPv6 Host names
def test_an_ipv6_host_the_server_serves_is_served(slots):
    """``--allow-host fd00::9`` (bare, as the start-up lists this machine's addresses) serves
    ``Host: [fd00::9]`` with and without a port; an unlisted IPv6 Host gets 403."""
    for host in (f"[{ALLOWED_V6}]:{slots.port}", f"[{ALLOWED_V6}]", "[FD00:0:0::9]", f"[{ALLOWED_V6}]:80"):
        r = fetch(slots, "/api/models", headers={"Host": host})
        assert r.status_code == 200, (host, r.status_code, r.text)
    for host in (f"[fd00::8]:{slots.port}", "[fd00::8]", ALLOWED_V6, f"{ALLOWED_V6}:{slots.port}", "[fd00::9"):
        r = fetch(slots, "/api/models", headers={"Host": host})
        assert r.status_code == 403, (host, r.status_code)


def test_the_machine_s_ipv6_addresses_are_served_on_a_wildcard_address(monkeypatch):
    """A server on every interface serves the names its start-up lists (``machine_names``, here made to
    include ``fd00::2``): the same ServeOptions as ``serve``, the API alone, on a loopback socket."""
    from grasp_explorer import guard
    from grasp_explorer.main import ServeOptions, build_app

    monkeypatch.setattr(guard, "machine_names", lambda: {"fd00::2", "pc1.lab.example", "192.0.2.2"})
    port = free_port()
    options = ServeOptions(host="0.0.0.0", port=port, token="a-test-token-123")
    access = options.access()
    assert "fd00::2" in access.allow_hosts
    config = {k: v for k, v in options.uvicorn_config().items() if k not in ("host", "port", "log_level")}
    with LiveServer(build_app(options.api_settings(), explorer=False, access=access), port=port, **config):
        bearer = {"Authorization": "Bearer a-test-token-123"}
        with httpx.Client(trust_env=False, timeout=10) as c:
            for host in ("[fd00::2]", f"[fd00::2]:{port}", "pc1.lab.example", f"192.0.2.2:{port}"):
                r = c.get(f"http://127.0.0.1:{port}/api/models", headers={**bearer, "Host": host})
                assert r.status_code == 200, (host, r.status_code, r.text)
            for host in ("[fd00::3]", f"[2001:db8::2]:{port}", "fd00::2"):
                r = c.get(f"http://127.0.0.1:{port}/api/models", headers={**bearer, "Host": host})
                assert r.status_code == 403, (host, r.status_code)


# ----------------------------------------------------------------------------- the rules, unit by unit
def test_the_slot_rules():
    from grasp_explorer.guard import (ConnectionSlots, client_address, head_length, per_address_cap,
                                      _allowed_name, split_host)
    from grasp_explorer.frontend.app import ADDRESS_FULL_MESSAGE, FULL_MESSAGE, ConnectionBudget

    assert per_address_cap(200, 0.25, 16) == 50 and per_address_cap(72, 0.25, 8) == 18
    assert per_address_cap(12, 0.25, 16) == 12 and per_address_cap(45, 0.25, 8) == 12
    assert per_address_cap(200, 1, 16) == 200
    for bad in (0, -1, 1.5, float("nan")):
        with pytest.raises(ValueError):
            per_address_cap(200, bad, 16)
    assert client_address("::ffff:192.0.2.7") == "192.0.2.7" and client_address("::1") == "::1"
    assert client_address(None) == "" and client_address("FD00::2") == "fd00::2"
    head = b"GET / HTTP/1.1\r\nHost: x\r\n\r\nbody"
    assert head_length(head, 100) == len(head) - 4 and head_length(b"GET / HTTP/1.1\nHost: x\n\n", 100) == 24
    assert head_length(b"GET / HTTP/1.1\r\nX: " + b"a" * 50, 16) == 69  # no end: all of it

    s = ConnectionSlots(limit=3, per_address=2, reserve=2)
    assert s.take("a") and s.take("a") and not s.take("a")  # the address's share
    assert s.take("b") and not s.take("c")  # the total
    s.give_back("a")
    assert s.take("c") and s.open == 3 and s.by_address == {"a": 1, "b": 1, "c": 1}
    first, second, third = object(), object(), object()
    assert s.wait_in_reserve(first) is None and s.wait_in_reserve(second) is None
    assert s.wait_in_reserve(third) is first and s.waiting == 2  # the oldest waiting one makes room
    s.done_waiting(second)
    assert s.waiting == 1 and ConnectionSlots(reserve=0).wait_in_reserve(first) is first
    with pytest.raises(ValueError):
        ConnectionSlots(limit=0)

    b = ConnectionBudget(3, per_address=2)
    assert b.admit("10.0.0.1") is None and b.admit("::ffff:10.0.0.1") is None
    assert b.admit("10.0.0.1") == ADDRESS_FULL_MESSAGE and b.from_address("10.0.0.1") == 2
    assert b.admit("10.0.0.2") is None and b.admit("10.0.0.3") == FULL_MESSAGE and b.refused == 2
    b.release("10.0.0.1", idle=True)
    assert b.open == 2 and b.closed_idle == 1 and b.admit("10.0.0.1") is None

    assert split_host("[FD00:0::2]:8000") == ("fd00::2", 8000) and split_host("fd00::2") == (None, None)
    assert _allowed_name("fd00::2") == ("fd00::2", None) and _allowed_name("[fd00::2]:81") == ("fd00::2", 81)
    assert _allowed_name("fd00::zz") == (None, None)


def test_the_limit_flags_reach_the_server():
    from grasp_explorer.cli import _parser, serve_options

    o = serve_options(_parser().parse_args(["serve", "--max-connections", "40", "--per-address-share", "0.5",
                                            "--idle-timeout", "1.5", "--ws-idle-timeout", "4",
                                            "--max-sessions", "40"]))
    assert (o.idle_timeout, o.ws_idle_timeout, o.per_address_share) == (1.5, 4, 0.5)
    http = o.uvicorn_config()["http"]
    assert (http.SLOTS.limit, http.SLOTS.per_address, http.IDLE_TIMEOUT) == (40, 20, 1.5)
    assert o.websockets_per_address() == 23  # half of 45, rounded up
    # By default: a quarter beyond loopback, where a class is many addresses; on loopback every client is
    # this machine, and there is no per-address cap (a class emulated from one machine, bench/bench_classroom.py).
    wide = serve_options(_parser().parse_args(["serve", "--host", "0.0.0.0"]))
    http = wide.uvicorn_config()["http"]
    assert (http.SLOTS.limit, http.SLOTS.per_address, http.IDLE_TIMEOUT) == (200, 50, 3.0)
    assert wide.websockets_per_address() == 18 and wide.ws_idle_timeout == 10.0
    default = serve_options(_parser().parse_args(["serve"]))
    assert default.uvicorn_config()["http"].SLOTS.per_address == 200 and default.websockets_per_address() == 72
    assert serve_options(_parser().parse_args(["serve", "--per-address-share", "0.25"])).websockets_per_address() == 18
    assert "limit_concurrency" not in default.uvicorn_config()
    for bad in ("0", "1.5", "x", "-0.25"):
        with pytest.raises(SystemExit):
            _parser().parse_args(["serve", "--per-address-share", bad])
    with pytest.raises(SystemExit):
        _parser().parse_args(["serve", "--idle-timeout", "0"])
