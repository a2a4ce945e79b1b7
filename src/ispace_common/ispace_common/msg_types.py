"""Message classes by their ROS 2 type name (``'pkg/msg/Type'``).

The one place that imports message classes by name (relays, recorder, player).
"""

from __future__ import annotations

import importlib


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


def import_message_type(name: str) -> type:
    """The rclpy message class for ``'pkg/msg/Type'`` (or ``'pkg/Type'``).

    :raises LookupError: the name is malformed or its package or type is not installed.
    """
    try:
        package, kind, type_name = split_type_name(name)
        cls = getattr(importlib.import_module(f'{package}.{kind}'), type_name)
    except (ImportError, AttributeError, ValueError) as exc:
        raise LookupError(f'cannot import message type {name!r}: {exc}') from exc
    if not isinstance(cls, type):
        raise LookupError(f'{name!r} is not a message class')
    return cls

