"""Message classes by their ROS 2 type name (``'pkg/msg/Type'``).

The one place that imports message classes by name (relays, bridges, recorder, player).
A name read from the outside (a bag's ``msgtype``, a Zenoh sample's metadata, the graph) is
checked before any import: only the message packages the project declares (and
``rcl_interfaces``, for ``/rosout``) are importable, so no peer or file can make a process
import another installed module. ``ISPACE_MESSAGE_PACKAGES`` (comma-separated package
names) adds packages, e.g. a real robot driver's own messages.
"""

from __future__ import annotations

import importlib
import os
import re

# The interface packages the project's package.xml files declare, and rcl_interfaces.
MESSAGE_PACKAGES = frozenset({
    'builtin_interfaces', 'diagnostic_msgs', 'geometry_msgs', 'lifecycle_msgs', 'nav_msgs',
    'rcl_interfaces', 'rosgraph_msgs', 'sensor_msgs', 'std_msgs', 'visualization_msgs'})
EXTRA_PACKAGES_ENV = 'ISPACE_MESSAGE_PACKAGES'
_PACKAGE = re.compile(r'[a-z][a-z0-9_]{0,99}')
_TYPE = re.compile(r'[A-Z][A-Za-z0-9]{0,99}')


def split_type_name(name: str) -> tuple[str, str, str]:
    """(package, kind, type) of ``'pkg/msg/Type'`` or ``'pkg/Type'`` (kind ``msg``).

    :raises ValueError: a name of another shape.
    """
    parts = name.split('/')
    if len(parts) == 2 and all(parts):
        return parts[0], 'msg', parts[1]
    if len(parts) == 3 and all(parts):
        return parts[0], parts[1], parts[2]
    raise ValueError(f'not a ROS 2 message type name: {name!r}')


def allowed_packages() -> frozenset[str]:
    """The packages whose messages may be imported: ours and ``$ISPACE_MESSAGE_PACKAGES``."""
    extra = {p.strip() for p in os.environ.get(EXTRA_PACKAGES_ENV, '').split(',')}
    return MESSAGE_PACKAGES | {p for p in extra if _PACKAGE.fullmatch(p)}


def check_type_name(name: str) -> tuple[str, str]:
    """(package, type) of a message type name on the allow list, checked without importing.

    :raises LookupError: malformed, not a ``msg``, or of a package not on the allow list.
    """
    try:
        package, kind, type_name = split_type_name(name)
    except ValueError as exc:
        raise LookupError(f'cannot import message type {name[:120]!r}: {exc}') from None
    if kind != 'msg' or not _TYPE.fullmatch(type_name) or not _PACKAGE.fullmatch(package):
        raise LookupError(f'cannot import message type {name[:120]!r}: not pkg/msg/Type')
    if package not in allowed_packages():
        raise LookupError(f'cannot import message type {name[:120]!r}: package {package!r} '
                          f'is not an allowed message package (${EXTRA_PACKAGES_ENV} adds '
                          'packages)')
    return package, type_name


def import_message_type(name: str) -> type:
    """The rclpy message class for ``'pkg/msg/Type'`` (or ``'pkg/Type'``).

    :raises LookupError: the name is malformed, its package is not on the allow list, or
        its package or type is not installed.
    """
    package, type_name = check_type_name(name)
    try:
        cls = getattr(importlib.import_module(f'{package}.msg'), type_name)
    except (ImportError, AttributeError) as exc:
        raise LookupError(f'cannot import message type {name!r}: {exc}') from exc
    if not isinstance(cls, type) or not hasattr(cls, '_TYPE_SUPPORT'):
        raise LookupError(f'{name!r} is not a message class')
    return cls
