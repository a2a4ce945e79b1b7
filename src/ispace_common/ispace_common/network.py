"""Network addresses: whether a bound or dialled host stays on this machine (no ROS)."""

from __future__ import annotations

import ipaddress


def is_loopback(host: str) -> bool:
    """Whether a server bound to ``host`` (or a peer dialled there) is on this machine only.

    127.0.0.0/8, ::1 (bracketed or not) and ``localhost``; a name or any other address is not.
    """
    host = host.strip()
    if host.startswith('[') and host.endswith(']'):
        host = host[1:-1]
    if host.lower() == 'localhost':
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False
