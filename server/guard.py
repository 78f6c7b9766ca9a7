"""Who may connect to ``grasp-explorer serve``, and for how long: the guards in front of its one port.

They protect the REST API and the explorer alike, which is why they live in the composition root
(:mod:`grasp_explorer.main` puts them in front of both) and follow Jupyter's rules:

* **Host** (:meth:`Access.host_allowed`): every request, HTTP or websocket, must name this server in
  its ``Host`` header: a loopback name (``localhost``, ``127.0.0.1``, ``[::1]``, any port), the address
  the server was told to listen on (and, on a wildcard address such as ``0.0.0.0``, this machine's
  names and primary addresses), or a name given with ``--allow-host`` (``*``: any).  Anything else is a
  403.  This is the defence against DNS rebinding, where a page of another site re-points its own
  name to 127.0.0.1 and would otherwise talk to the server with the user's browser.
* **Origin** (:meth:`Access.origin_allowed`): a websocket opened by a browser carries the ``Origin``
  of the page that opened it; it must be this server's own (the same scheme, host and port as the
  ``Host`` header) or one given with ``--allow-origin``.  A websocket without an ``Origin`` (not a
  browser: a script, ``tests/viser_wire.py``) is let through.
* **Token** (:meth:`Access.check`): with a token (``--token``, or a random one when the server listens
  beyond loopback), every request but ``GET /api/health`` (the health check) must carry it: as
  ``Authorization: Bearer <token>``, as the cookie a first visit to ``/?token=<token>`` sets (HttpOnly,
  SameSite=Strict; the visit is redirected to the same address without the token), or as a
  ``?token=`` query parameter.  Without it: 401; with a wrong one: 403.
* **Time and count** (:func:`guarded_h11`): a new connection must deliver its first request head
  within ``idle_timeout`` seconds, later ones within ``header_timeout`` seconds, and a body within
  ``body_timeout`` seconds, or it is answered 408 and closed (uvicorn itself has a keep-alive
  timeout but no header or body timeout, so a client that sends its request a byte at a time would
  hold a connection for ever).  Connections are counted (:class:`ConnectionSlots`) in all and per
  client address; past either limit ``GET /api/health`` is still answered, anything else gets 503
  with ``Retry-After``.  A request head longer than the limit gets 431, however it arrives.

:class:`AccessGuard` applies :meth:`Access.check` to every request the ASGI application gets; the
explorer applies the same check to Viser's own port when ``--viser-port`` serves it directly
(:class:`grasp_explorer.frontend.app.Explorer` takes :meth:`Access.check` as its ``gate``).
"""

from __future__ import annotations

import hmac
import html
import ipaddress
import json
import logging
import math
import re
import socket
from collections import OrderedDict
from dataclasses import dataclass
from typing import Any, Iterable, NamedTuple, Optional, Sequence
from urllib.parse import parse_qsl, quote, urlencode, urlsplit

from .addresses import client_address  # noqa: F401 - also the guard's name for it
from .csp import STATIC_POLICY

#: The health check (Docker's HEALTHCHECK, load balancers): served without the token, and past the
#: connection limits (see :class:`ConnectionSlots`).
HEALTH_PATH = "/api/health"
#: Paths served without the token: the health check.
OPEN_PATHS = frozenset({HEALTH_PATH})
#: The characters a token may have: it travels in URLs, cookies and headers unescaped.
TOKEN_CHARS = frozenset("ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789-_.~")
MIN_TOKEN_LENGTH = 8
DEFAULT_PORTS = {"http": 80, "https": 443, "ws": 80, "wss": 443}

log = logging.getLogger("grasp_explorer.guard")


class Reply(NamedTuple):
    """What a guard answers instead of the application: a status, headers and a short body."""

    status: int
    headers: list[tuple[str, str]]
    body: bytes


# ------------------------------------------------------------------------------------ names
def split_host(value: str) -> tuple[Optional[str], Optional[int]]:
    """``(name, port)`` of a ``Host`` header value (``name`` lower case, IPv6 without brackets; port
    None when absent); ``(None, None)`` when the value is not a host."""
    value = value.strip().lower()
    port: Optional[int] = None
    if value.startswith("["):
        end = value.find("]")
        if end < 0:
            return None, None
        name, rest = value[1:end], value[end + 1:]
        if rest:
            if not (rest.startswith(":") and rest[1:].isdigit()):
                return None, None
            port = int(rest[1:])
        try:
            name = str(ipaddress.IPv6Address(name))  # one spelling of each address: [FD00:0::2] is fd00::2
        except ValueError:
            return None, None
    else:
        if value.count(":") > 1:  # a bare IPv6 address is not a Host
            return None, None
        name, sep, port_text = value.partition(":")
        if sep:
            if not port_text.isdigit():
                return None, None
            port = int(port_text)
    name = name.rstrip(".")
    if not name or any(c in name for c in "/\\@ \t?#%"):
        return None, None
    if port is not None and not 0 < port < 65536:
        return None, None
    return name, port


def _allowed_name(pattern: str) -> tuple[Optional[str], Optional[int]]:
    """``(name, port)`` of an ``allow_hosts`` entry: what :func:`split_host` takes (``name``,
    ``name:port``, ``[v6]``, ``[v6]:port``), or a bare IPv6 address (``fd00::2``: how
    :func:`served_names` lists this machine's addresses, and how one may be given to ``--allow-host``)."""
    name, port = split_host(pattern)
    if name is None and pattern.count(":") > 1:
        try:
            return str(ipaddress.IPv6Address(pattern.strip().lower())), None
        except ValueError:
            pass
    return name, port


def is_loopback_name(name: str) -> bool:
    """``localhost`` (and its subdomains, which browsers resolve to loopback themselves) or a loopback
    address (127.0.0.0/8, ::1)."""
    name = name.lower().strip("[]").rstrip(".")
    if name == "localhost" or name.endswith(".localhost"):
        return True
    try:
        return ipaddress.ip_address(name).is_loopback
    except ValueError:
        return False


def is_wildcard(host: str) -> bool:
    """Does listening on ``host`` mean every interface?"""
    return host.strip("[]") in ("", "0.0.0.0", "::", "*")


def binds_beyond_loopback(host: str) -> bool:
    """Does ``--host host`` make the server reachable from other machines (a wildcard, a non-loopback
    address, or a name that resolves to one)?"""
    if is_wildcard(host):
        return True
    if is_loopback_name(host):
        return False
    try:
        ipaddress.ip_address(host.strip("[]"))
        return True  # an address, and not a loopback one
    except ValueError:
        pass
    try:
        infos = socket.getaddrinfo(host, None, type=socket.SOCK_STREAM)
    except OSError:
        return True  # cannot tell: assume the worst
    return not infos or any(not is_loopback_name(str(info[4][0]).split("%")[0]) for info in infos)


def _primary_addresses() -> set[str]:
    """The addresses this machine would use to reach the network (no packet is sent: connecting a UDP
    socket only chooses a route)."""
    found = set()
    for family, target in ((socket.AF_INET, ("192.0.2.1", 9)), (socket.AF_INET6, ("2001:db8::1", 9))):
        try:
            with socket.socket(family, socket.SOCK_DGRAM) as s:
                s.connect(target)
                found.add(str(s.getsockname()[0]).split("%")[0])
        except OSError:
            pass
    return found


def machine_names() -> set[str]:
    """This machine's host name, fully qualified name, their addresses and its primary addresses: the
    names other machines reach it by when the server listens on every interface."""
    names = set()
    try:
        names.add(socket.gethostname())
        names.add(socket.getfqdn())
    except OSError:
        pass
    for name in list(names):
        try:
            names.update(str(i[4][0]).split("%")[0] for i in socket.getaddrinfo(name, None, type=socket.SOCK_STREAM))
        except OSError:
            pass
    names |= _primary_addresses()
    return {n.lower().rstrip(".") for n in names if n and not is_wildcard(n)}


def served_names(host: str) -> tuple[str, ...]:
    """The names, beyond loopback, a server listening on ``host`` answers to without ``--allow-host``."""
    if is_wildcard(host):
        return tuple(sorted(machine_names()))
    if is_loopback_name(host):
        return ()
    names = {host.strip("[]").lower().rstrip(".")}
    try:
        names.update(str(i[4][0]).split("%")[0] for i in socket.getaddrinfo(host, None, type=socket.SOCK_STREAM))
    except OSError:
        pass
    return tuple(sorted(names))


def _origin(value: str) -> Optional[tuple[str, str, int]]:
    """``(scheme, host, port)`` of an origin (``null`` and anything else that is not one: None)."""
    try:
        parts = urlsplit(value.strip())
        scheme, host, port = parts.scheme.lower(), parts.hostname, parts.port
    except ValueError:
        return None
    if scheme not in ("http", "https") or not host or parts.path not in ("", "/") or parts.query:
        return None
    host = host.lower().rstrip(".")
    if ":" in host:  # an IPv6 address: spelt as split_host spells it
        try:
            host = str(ipaddress.IPv6Address(host))
        except ValueError:
            return None
    return scheme, host, port or DEFAULT_PORTS[scheme]


def valid_token(token: str) -> bool:
    return len(token) >= MIN_TOKEN_LENGTH and set(token) <= TOKEN_CHARS


# ------------------------------------------------------------------------------------ the rules
@dataclass(frozen=True)
class Access:
    """Who may use the server (see the module docstring)."""

    #: Host names served beyond loopback (``--allow-host``, plus the names of the listening address):
    #: ``name``, ``name:port``, ``*.domain`` (its subdomains) or ``*`` (any Host).
    allow_hosts: tuple[str, ...] = ()
    #: Origins a browser's websocket may come from besides the server's own (``--allow-origin``):
    #: ``scheme://host[:port]`` or ``*``.
    allow_origins: tuple[str, ...] = ()
    #: The token every request must carry (None: none needed).
    token: Optional[str] = None
    #: The name of the cookie that carries the token.
    cookie_name: str = "grasp_explorer_token"
    open_paths: frozenset[str] = OPEN_PATHS

    def __post_init__(self) -> None:
        if self.token is not None and not valid_token(self.token):
            raise ValueError(f"a token needs at least {MIN_TOKEN_LENGTH} characters out of A-Z a-z 0-9 - _ . ~")

    # --- Host
    def host_allowed(self, host: str) -> bool:
        if "*" in self.allow_hosts:
            return True
        name, port = split_host(host)
        if name is None:
            return False
        if is_loopback_name(name):
            return True
        for pattern in self.allow_hosts:
            p_name, p_port = _allowed_name(pattern[2:] if pattern.startswith("*.") else pattern)
            if p_name is None or (p_port is not None and p_port != port):
                continue
            if name.endswith("." + p_name) if pattern.startswith("*.") else name == p_name:
                return True
        return False

    # --- Origin
    def origin_allowed(self, origin: str, host: str, secure: bool = False) -> bool:
        """May a browser page of ``origin`` open a websocket on this server (reached as ``host``)?"""
        if "*" in self.allow_origins:
            return True
        seen = _origin(origin)
        if seen is None:
            return False
        if any(seen == _origin(a) for a in self.allow_origins):
            return True
        name, port = split_host(host)
        scheme = "https" if secure else "http"
        return name is not None and seen == (scheme, name, port or DEFAULT_PORTS[scheme])

    # --- the token
    def _is_token(self, value: Optional[str]) -> bool:
        return value is not None and self.token is not None and hmac.compare_digest(
            value.encode("utf-8", "replace"), self.token.encode())

    def cookie(self, secure: bool = False) -> str:
        """The ``Set-Cookie`` value that carries the token."""
        return f"{self.cookie_name}={self.token}; Path=/; HttpOnly; SameSite=Strict" + ("; Secure" if secure else "")

    def check(self, path: str, query: str, headers: Iterable[tuple[str, str]], *, method: str = "GET",
              websocket: bool = False, secure: bool = False) -> Optional[Reply]:
        """None if the request may go on to the application; otherwise what to answer instead.

        ``headers`` are ``(name, value)`` pairs, names in any case; ``query`` is the raw query string.
        """
        headers = [(k.lower(), v) for k, v in headers]
        api = path == "/api" or path.startswith("/api/")

        def first(name: str) -> Optional[str]:
            return next((v for k, v in headers if k == name), None)

        hosts = [v for k, v in headers if k == "host"]
        if len(hosts) != 1:
            return refusal(400, "a request needs exactly one Host header", api)
        host = hosts[0]
        if not self.host_allowed(host):
            name = split_host(host)[0] or host
            return refusal(403, f"this server does not answer to the host name {name!r} (a defence against DNS "
                                f"rebinding); to serve it under that name, start it with --allow-host {name}", api)
        if websocket:
            origin = first("origin")
            if origin is not None and not self.origin_allowed(origin, host, secure):
                return refusal(403, f"websocket from a page of another site ({origin}) refused; to allow it, start "
                                    "the server with --allow-origin ORIGIN", api)
        if self.token is None or path in self.open_paths:
            return None
        if method == "OPTIONS" and not websocket and first("access-control-request-method") is not None:
            return None  # a CORS preflight never carries credentials; CORS itself answers it
        bearer = None
        auth = first("authorization")
        if auth is not None and auth[:7].lower() == "bearer ":
            bearer = auth[7:].strip()
        cookies = [c for k, v in headers if k == "cookie" for c in _cookies(v, self.cookie_name)]
        pairs = parse_qsl(query, keep_blank_values=True)
        given = [v for k, v in pairs if k == "token"]
        if given and self._is_token(given[0]) and method in ("GET", "HEAD") and not websocket and not api:
            # The first visit with the printed URL: keep the token in a cookie, show the clean URL.
            rest = urlencode([(k, v) for k, v in pairs if k != "token"])
            # (Re-quoted, and never "//host": the Location stays on this server.)
            clean = "/" + quote(path.lstrip("/\\"), safe="/:@!$&'()*+,;=-._~") + ("?" + rest if rest else "")
            common = [("set-cookie", self.cookie(secure)), ("cache-control", "no-store"),
                      ("referrer-policy", "no-referrer")]
            if first("sec-fetch-site") == "cross-site":
                # Followed from a page of another site (a course page, a chat): a browser does not send a
                # SameSite=Strict cookie on a redirect of that navigation, so the page itself moves on to
                # the clean URL, a navigation of this site's own that carries the cookie.
                body = _HOP.format(url=html.escape(clean, quote=True)).encode()
                return Reply(200, [*common, ("content-type", "text/html; charset=utf-8"),
                                   ("content-security-policy", STATIC_POLICY),
                                   ("content-length", str(len(body)))], body)
            return Reply(302, [("location", clean), *common, ("content-length", "0")], b"")
        if self._is_token(bearer) or any(self._is_token(c) for c in cookies) or (given and self._is_token(given[0])):
            return None
        if bearer is not None or cookies or given:
            return refusal(403, "wrong access token: open the address the server printed when it started "
                                "(it ends in ?token=...)", api, auth=True)
        return refusal(401, "this server needs its access token: open the address it printed when it started "
                            "(it ends in ?token=...), or send the header 'Authorization: Bearer <token>'", api, auth=True)


_HOP = ('<!doctype html><meta charset="utf-8"><meta http-equiv="refresh" content="0; url={url}">'
        '<title>Grasp Explorer</title><p><a href="{url}">Open the explorer</a></p>')


def _cookies(header: str, name: str) -> list[str]:
    out = []
    for part in header.split(";"):
        k, sep, v = part.strip().partition("=")
        if sep and k == name:
            out.append(v.strip().strip('"'))
    return out


def refusal(status: int, message: str, api: bool, auth: bool = False) -> Reply:
    """A short refusal: JSON ``{"detail": ...}`` under ``/api``, plain text elsewhere."""
    if api:
        body, ctype = json.dumps({"detail": message}).encode(), "application/json"
    else:
        body, ctype = (message + "\n").encode(), "text/plain; charset=utf-8"
    headers = [("content-type", ctype), ("content-length", str(len(body))), ("cache-control", "no-store")]
    if auth and status == 401:
        headers.append(("www-authenticate", 'Bearer realm="grasp-explorer"'))
    return Reply(status, headers, body)


# ------------------------------------------------------------------------------------ ASGI
class AccessGuard:
    """ASGI middleware: :meth:`Access.check` on every HTTP request and websocket, before the application."""

    def __init__(self, app, access: Access) -> None:
        self.app = app
        self.access = access

    async def __call__(self, scope, receive, send) -> None:
        kind = scope["type"]
        if kind not in ("http", "websocket"):
            await self.app(scope, receive, send)
            return
        headers = [(k.decode("latin-1"), v.decode("latin-1")) for k, v in scope.get("headers", ())]
        reply = self.access.check(scope.get("path", "/"), scope.get("query_string", b"").decode("latin-1"), headers,
                                  method=scope.get("method", "GET"), websocket=kind == "websocket",
                                  secure=scope.get("scheme") in ("https", "wss"))
        if reply is None:
            await self.app(scope, receive, send)
            return
        raw = [(k.encode("latin-1"), v.encode("latin-1")) for k, v in reply.headers]
        if kind == "http":
            await send({"type": "http.response.start", "status": reply.status, "headers": raw})
            await send({"type": "http.response.body", "body": reply.body})
            return
        await receive()  # websocket.connect
        if "websocket.http.response" in scope.get("extensions", {}):
            await send({"type": "websocket.http.response.start", "status": reply.status, "headers": raw})
            await send({"type": "websocket.http.response.body", "body": reply.body})
        else:  # the server cannot send a status: a refused handshake (uvicorn: 403)
            await send({"type": "websocket.close", "code": 1008})


# ------------------------------------------------------------------------------------ time and count
#: Defaults of ``grasp-explorer serve`` (seconds): see the README, "In front of a class".
HEADER_TIMEOUT = 10.0
BODY_TIMEOUT = 30.0
KEEP_ALIVE_TIMEOUT = 5
#: Seconds a new connection has to send its first request head (``--idle-timeout``; the header timeout
#: when that is shorter).  A browser sends its head as soon as it has connected; a connection that
#: has sent nothing, or half a request line, after this long is holding a slot, and is closed.  Later
#: requests on a kept-alive connection have :data:`HEADER_TIMEOUT`.
IDLE_TIMEOUT = 3.0
#: Seconds an explorer websocket has to send its first message (``--ws-idle-timeout``): what Viser's
#: client sends first, its camera report, once its page has drawn its canvas.  Measured with Chromium
#: on a quiet 2-core machine, four to eight pages opened at once: 0.7-4.2 s from the websocket
#: opening; a page closed before it spoke reconnects by itself (a background tab once it has the focus).
WS_IDLE_TIMEOUT = 10.0
#: The share of the connection slots (``--max-connections``) and of the explorer's websocket slots that
#: one client address may hold (``--per-address-share``) on a server reachable beyond loopback: a
#: classroom is many addresses, and one of them cannot take every slot.  On loopback every client is
#: this machine, and ``serve`` sets no per-address cap unless given one.  1: no per-address cap (behind
#: a reverse proxy every client has the proxy's address).
PER_ADDRESS_SHARE = 0.25
#: ... but never fewer than these per address (and never more than the total): what one person's
#: browser uses (6 connections per server, a few tabs).
MIN_CONNECTIONS_PER_ADDRESS = 16
MIN_WEBSOCKETS_PER_ADDRESS = 8
#: Connections past the limits taken in at once to read their first head: ``GET /api/health`` is
#: answered on them, anything else gets 503.  When the reserve is full, the oldest of its connections
#: that is still waiting for its head is answered 503 and closed, so idle clients cannot hold it.
RESERVE_CONNECTIONS = 32
#: The ``Retry-After`` (seconds) of a 503 past the connection limits: slots held by idle clients are
#: free after :data:`IDLE_TIMEOUT`.
RETRY_AFTER = 5
#: After refusing a request head that is too large, read (and drop) what the client still sends for
#: at most this long and this many bytes before closing, so that the answer is not lost to a TCP reset.
LINGER_SECONDS = 2.0
LINGER_BYTES = 1 << 20

_TIMEOUT_BODY = b"request not received in time\n"
_TIMEOUT_RESPONSE = (b"HTTP/1.1 408 Request Timeout\r\ncontent-type: text/plain; charset=utf-8\r\nconnection: close\r\n"
                     b"content-length: " + str(len(_TIMEOUT_BODY)).encode() + b"\r\n\r\n" + _TIMEOUT_BODY)
BUSY_MESSAGE = ("this server is serving as many connections as it can, or as many as one address may: try again "
                "in a few seconds (GET /api/health is answered all the same)")
_BUSY_BODY = (BUSY_MESSAGE + "\n").encode()
_BUSY_RESPONSE = (b"HTTP/1.1 503 Service Unavailable\r\ncontent-type: text/plain; charset=utf-8\r\n"
                  b"retry-after: " + str(RETRY_AFTER).encode() + b"\r\nconnection: close\r\ncontent-length: "
                  + str(len(_BUSY_BODY)).encode() + b"\r\n\r\n" + _BUSY_BODY)
#: The end of a request head (h11 also takes a bare LF as a line end).
_HEAD_END = re.compile(rb"\n\r?\n")


def _head_too_large_response(limit: int) -> bytes:
    body = f"request head (request line and headers) larger than {limit} bytes\n".encode()
    return (b"HTTP/1.1 431 Request Header Fields Too Large\r\ncontent-type: text/plain; charset=utf-8\r\n"
            b"connection: close\r\ncontent-length: " + str(len(body)).encode() + b"\r\n\r\n" + body)


def head_length(data: bytes, limit: int) -> int:
    """The bytes of the request head at the start of ``data`` (up to and with the blank line that ends
    it; all of ``data`` if it has none), looked for in the first ``limit`` + 4 bytes only."""
    end = _HEAD_END.search(data, 0, limit + 4)
    return end.end() if end is not None else len(data)


def per_address_cap(total: int, share: float, floor: int) -> int:
    """How many of ``total`` slots one client address may hold: ``share`` of them (rounded up), at least
    ``floor``, at most ``total``."""
    if not 0 < share <= 1:
        raise ValueError(f"a per-address share must be a number in (0, 1], not {share!r}")
    return min(total, max(floor, math.ceil(total * share)))


class ConnectionSlots:
    """The connections one server serves at once (:func:`guarded_h11` counts them from the moment they
    are accepted until they close, a websocket until it closes): at most ``limit`` in all (None: no
    limit) and at most ``per_address`` from one client address (None: no cap of its own).

    A connection past either is taken into the *reserve* instead (at most ``reserve`` of them waiting
    for their first head; when it is full, the oldest waiting one is answered 503 and closed to make
    room): it must send its head within the idle timeout like any other, ``GET /api/health`` is
    answered on it, anything else (websockets too) gets 503 with ``Retry-After``, and it is closed after
    that one answer.  So the health check is answered when every slot is taken, and no idle client
    holds a slot, or the reserve, for longer than the idle timeout.  One event loop uses it (no lock)."""

    def __init__(self, limit: Optional[int] = None, per_address: Optional[int] = None,
                 reserve: int = RESERVE_CONNECTIONS) -> None:
        for name, value in (("limit", limit), ("per_address", per_address)):
            if value is not None and (not isinstance(value, int) or value < 1):
                raise ValueError(f"{name} must be a positive number of connections or None, not {value!r}")
        if not isinstance(reserve, int) or reserve < 0:
            raise ValueError(f"reserve must be a number of connections >= 0, not {reserve!r}")
        self.limit = limit
        self.per_address = per_address
        self.reserve = reserve
        #: Connections holding a slot, in all and by client address.
        self.open = 0
        self.by_address: dict[str, int] = {}
        #: Connections past the limits answered 503 (on their request, or turned away from a full reserve).
        self.refused = 0
        self._waiting: OrderedDict[Any, None] = OrderedDict()  # reserve connections waiting for a head

    def take(self, address: str) -> bool:
        """A slot for a new connection from ``address`` (False: none free, in all or for that address)."""
        if self.limit is not None and self.open >= self.limit:
            return False
        if self.per_address is not None and self.by_address.get(address, 0) >= self.per_address:
            return False
        self.open += 1
        self.by_address[address] = self.by_address.get(address, 0) + 1
        return True

    def give_back(self, address: str) -> None:
        """The slot a connection from ``address`` took is free again (once per slot)."""
        self.open = max(0, self.open - 1)
        left = self.by_address.get(address, 0) - 1
        if left > 0:
            self.by_address[address] = left
        else:
            self.by_address.pop(address, None)

    def wait_in_reserve(self, connection: Any) -> Optional[Any]:
        """Put ``connection`` in the reserve; the connection to turn away to make room (None: none; the
        connection itself when there is no reserve)."""
        if self.reserve == 0:
            return connection
        victim = None
        if len(self._waiting) >= self.reserve:
            victim, _ = self._waiting.popitem(last=False)
        self._waiting[connection] = None
        return victim

    def done_waiting(self, connection: Any) -> None:
        """``connection`` has sent its head (or gone): it is no longer waiting in the reserve."""
        self._waiting.pop(connection, None)

    @property
    def waiting(self) -> int:
        """Reserve connections waiting for their head."""
        return len(self._waiting)


def guarded_h11(header_timeout: float = HEADER_TIMEOUT, body_timeout: float = BODY_TIMEOUT, *,
                idle_timeout: float = IDLE_TIMEOUT, max_connections: Optional[int] = None,
                per_address: Optional[int] = None, reserve: int = RESERVE_CONNECTIONS):
    """uvicorn's h11 protocol with time limits, connection slots and a head limit that holds (pass it as
    ``uvicorn.run(http=...)``; each call makes the protocol of one server, with its own slots).

    * **Time**: a new connection must send its first request head within ``idle_timeout`` seconds (or
      ``header_timeout`` if that is shorter); a later request on a kept-alive connection its head within
      ``header_timeout`` seconds; a request's body must arrive within ``body_timeout`` seconds of its
      head.  Otherwise the connection is answered ``408 Request Timeout`` (when some of the request had
      arrived) and closed.  An idle kept-alive connection is closed by uvicorn's own
      ``timeout_keep_alive`` first.  A websocket upgrade leaves the protocol, and these timers, behind.
    * **Count**: :class:`ConnectionSlots` (``max_connections`` in all, ``per_address`` from one client
      address, ``reserve``) in place of uvicorn's ``limit_concurrency``, which answers every request 503
      past its limit, the health check too.  The class's ``SLOTS`` is that server's count.
    * **Head size**: a request head longer than uvicorn's ``h11_max_incomplete_event_size`` is answered
      ``431 Request Header Fields Too Large`` and the connection closed, however the head arrives (h11
      itself bounds only a head still incomplete, so a large head sent in one piece got through; and
      uvicorn answers h11's own refusal with a bare 400).
    """
    import h11
    from uvicorn.protocols.http.h11_impl import H11Protocol

    try:
        from h11._connection import DEFAULT_MAX_INCOMPLETE_EVENT_SIZE as default_head_limit
    except ImportError:  # pragma: no cover - h11 moved it
        default_head_limit = 16 * 1024
    for name, value in (("header_timeout", header_timeout), ("body_timeout", body_timeout),
                        ("idle_timeout", idle_timeout)):
        if not (isinstance(value, (int, float)) and 0 < value < math.inf):
            raise ValueError(f"{name} must be a positive number of seconds, not {value!r}")
    slots = ConnectionSlots(max_connections, per_address, reserve)

    class GuardedConnection(h11.Connection):
        """h11's server side that refuses a request head longer than ``head_limit`` bytes, complete or not
        (``refuse`` answers it; from then on it has no more events)."""

        def __init__(self, head_limit: int, refuse) -> None:
            super().__init__(h11.SERVER, head_limit)
            self.head_limit = head_limit
            self.refuse = refuse
            self.refused = False

        def next_event(self):
            if self.refused:
                return h11.NEED_DATA
            if self.their_state is h11.IDLE:
                data = self.trailing_data[0]
                if data and head_length(data, self.head_limit) > self.head_limit:
                    self.refused = True
                    self.refuse()
                    return h11.NEED_DATA
            return super().next_event()

    class GuardedH11Protocol(H11Protocol):
        HEADER_TIMEOUT = header_timeout
        BODY_TIMEOUT = body_timeout
        IDLE_TIMEOUT = idle_timeout
        SLOTS = slots

        def __init__(self, *args, **kwargs) -> None:
            super().__init__(*args, **kwargs)
            limit = self.config.h11_max_incomplete_event_size
            self.conn = GuardedConnection(limit if limit is not None else default_head_limit, self._guard_too_large)

        def connection_made(self, transport) -> None:  # type: ignore[override]
            self._guard_timer = None
            self._guard_phase: Optional[str] = None
            self._guard_seconds = 0.0
            self._guard_done = False
            self._guard_first = True  # the first request head is still to come
            self._guard_slot = False  # holds a slot of SLOTS (given back when it closes)
            self._guard_reserve = False  # past the limits: one answer, health or 503
            self._guard_draining = 0  # bytes dropped after a refused head (0: not draining)
            super().connection_made(transport)
            self._guard_address = client_address(self.client[0] if self.client else None)
            if self.SLOTS.take(self._guard_address):
                self._guard_slot = True
            else:
                self._guard_to_reserve()
                if self._guard_done:
                    return
            self._guard_watch()

        def data_received(self, data: bytes) -> None:
            if self._guard_draining:
                self._guard_draining += len(data)
                if self._guard_draining > LINGER_BYTES:
                    self.transport.close()
                return
            super().data_received(data)
            self._guard_watch()

        def on_response_complete(self) -> None:
            super().on_response_complete()
            self._guard_watch()

        def handle_websocket_upgrade(self, event) -> None:
            self._guard_stop()
            if self._guard_reserve:  # no websocket past the limits
                self._guard_turn_away()
                return
            super().handle_websocket_upgrade(event)
            websocket = self.transport.get_protocol()
            if self._guard_slot and websocket is not self:  # the websocket keeps the slot until it closes
                self._guard_slot = False
                lost, address = websocket.connection_lost, self._guard_address

                def connection_lost(exc, _lost=lost, _slots=self.SLOTS) -> None:
                    try:
                        _lost(exc)
                    finally:
                        _slots.give_back(address)

                websocket.connection_lost = connection_lost

        def connection_lost(self, exc) -> None:
            self._guard_stop()
            self.SLOTS.done_waiting(self)
            if self._guard_slot:
                self._guard_slot = False
                self.SLOTS.give_back(self._guard_address)
            super().connection_lost(exc)

        # --- past the limits
        def _guard_to_reserve(self) -> None:
            self._guard_reserve = True
            self.deadline = 0.0  # uvicorn: no keep-alive
            self.app = _reserve_app(self.app, self.SLOTS)
            victim = self.SLOTS.wait_in_reserve(self)
            if victim is not None:
                victim._guard_turn_away()

        def _guard_turn_away(self) -> None:
            """503 (Retry-After) before reading a request, and close."""
            self.SLOTS.refused += 1
            self.SLOTS.done_waiting(self)
            self._guard_stop()
            if not self.transport.is_closing():
                self.transport.write(_BUSY_RESPONSE)
                self.transport.close()

        # --- a head too large
        def _guard_too_large(self) -> None:
            limit = self.conn.head_limit
            if self.logger.isEnabledFor(logging.INFO):
                client = "%s:%d - " % self.client if self.client else ""
                self.logger.info("%srequest head larger than %d bytes: 431, connection closed", client, limit)
            self._guard_stop()
            self.SLOTS.done_waiting(self)
            if self.transport.is_closing():
                return
            self.transport.write(_head_too_large_response(limit))
            # A lingering close: the client may still be sending its head; closing with unread data would
            # reset the connection, and the client could lose the answer.
            self._guard_draining = 1
            try:
                self.transport.write_eof()
            except (OSError, RuntimeError, NotImplementedError):
                self.transport.close()
                return
            self.loop.call_later(LINGER_SECONDS, self.transport.close)

        # --- the timers
        def _guard_stop(self) -> None:
            self._guard_done = True
            self._guard_set(None)

        def _guard_set(self, phase: Optional[str]) -> None:
            if self._guard_timer is not None:
                self._guard_timer.cancel()
                self._guard_timer = None
            self._guard_phase = phase
            if phase == "headers":
                self._guard_seconds = (min(self.IDLE_TIMEOUT, self.HEADER_TIMEOUT) if self._guard_first
                                       else self.HEADER_TIMEOUT)
            elif phase == "body":
                self._guard_seconds = self.BODY_TIMEOUT
            if phase is not None:
                self._guard_timer = self.loop.call_later(self._guard_seconds, self._guard_expired, phase)

        def _guard_watch(self) -> None:
            if self._guard_done or self.transport is None or self.transport.is_closing():
                return
            state = self.conn.their_state
            phase = "headers" if state is h11.IDLE else "body" if state is h11.SEND_BODY else None
            if phase != self._guard_phase:
                if self._guard_phase == "headers":  # a request head has arrived
                    self._guard_first = False
                    self.SLOTS.done_waiting(self)
                self._guard_set(phase)

        def _guard_expired(self, phase: str) -> None:
            self._guard_timer = None
            if self._guard_done or self.transport.is_closing() or phase != self._guard_phase:
                return
            state = self.conn.their_state
            if (phase == "headers") != (state is h11.IDLE) or (phase == "body") != (state is h11.SEND_BODY):
                return
            cycle = self.cycle if phase == "body" else None
            started = self.conn.trailing_data[0] if phase == "headers" else True
            if self.logger.isEnabledFor(logging.INFO):
                client = "%s:%d - " % self.client if self.client else ""
                self.logger.info("%srequest %s not received within %g s: connection closed", client, phase,
                                 self._guard_seconds)
            if started and (cycle is None or not cycle.response_started):
                self.transport.write(_TIMEOUT_RESPONSE)
            if cycle is not None:  # the application sees a disconnect; its later sends are dropped
                cycle.response_started = True
                cycle.disconnected = True
                cycle.message_event.set()
            self._guard_stop()
            self.SLOTS.done_waiting(self)
            self.transport.close()

    return GuardedH11Protocol


def _reserve_app(app, slots: ConnectionSlots):
    """The ASGI application of a connection past the limits: the health check (``GET``/``HEAD``), closing
    the connection after it; anything else 503 with ``Retry-After``."""

    async def reserve(scope, receive, send) -> None:
        if scope["type"] == "http" and scope.get("path") == HEALTH_PATH and scope.get("method") in ("GET", "HEAD"):
            async def send_and_close(message) -> None:
                if message["type"] == "http.response.start":
                    message = {**message, "headers": [*message.get("headers", ()), (b"connection", b"close")]}
                await send(message)

            await app(scope, receive, send_and_close)
            return
        slots.refused += 1
        path = scope.get("path", "/")
        reply = refusal(503, BUSY_MESSAGE, path == "/api" or path.startswith("/api/"))
        headers = [(k.encode("latin-1"), v.encode("latin-1")) for k, v in reply.headers]
        headers += [(b"retry-after", str(RETRY_AFTER).encode()), (b"connection", b"close")]
        await send({"type": "http.response.start", "status": 503, "headers": headers})
        await send({"type": "http.response.body", "body": reply.body})

    return reserve


def check_token_option(token: Optional[str], flag: str = "--token") -> Optional[str]:
    """The token of ``--token`` / ``$GRASP_EXPLORER_TOKEN`` (None or empty: none given), or ValueError
    naming ``flag``."""
    if not token:
        return None
    if not valid_token(token):
        raise ValueError(f"{flag} needs at least {MIN_TOKEN_LENGTH} characters out of A-Z a-z 0-9 - _ . ~")
    return token


def hosts_and_names(host: str, extra: Sequence[str]) -> tuple[str, ...]:
    """``allow_hosts`` of a server listening on ``host``: the names it is served under plus ``extra``."""
    seen: dict[str, None] = {}
    for name in (*served_names(host), *extra):
        seen.setdefault(name, None)
    return tuple(seen)
