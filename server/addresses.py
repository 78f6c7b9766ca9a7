"""A client's IP address as the server counts it (its connection slots, the explorer's tabs per address).

Pure standard library: the guard (:mod:`grasp_explorer.guard`) and the explorer
(:mod:`grasp_explorer.frontend.app`) both count clients by it, so that one client is one key in both.
"""

from __future__ import annotations

import ipaddress
from typing import Optional


def client_address(host: Optional[str]) -> str:
    """The address a client is counted under: an IPv4-mapped IPv6 address (``::ffff:a.b.c.d``, a dual-stack
    socket's IPv4 client) as its IPv4 address, an IPv6 address in its one spelling (``FD00::2`` is
    ``fd00::2``; a zone ``%eth0`` dropped), others as given ('' when unknown, a Unix socket).

    >>> client_address("::ffff:192.0.2.7"), client_address("FD00::2"), client_address(None)
    ('192.0.2.7', 'fd00::2', '')
    """
    if not host:
        return ""
    try:
        address = ipaddress.ip_address(host.split("%")[0])
    except ValueError:
        return host
    mapped = getattr(address, "ipv4_mapped", None)
    return str(mapped if mapped is not None else address)
