"""rosbag2 bags on the ``rosbags`` library: the error, the type store and topic names.

No rclpy node in the bag modules: this one holds what they share (the package's public
names for other packages: :class:`BagError`, :func:`typestore`); ``qos`` converts QoS
profiles between rclpy and the bag and chooses the recorder's and player's profiles,
``writer`` writes a bag atomically and ``reader`` reads one back with every record checked
(and formats ``ispace bag info``). The recorder and player nodes are ``record`` and
``replay``; the commands ``ispace record``, ``replay`` and ``bag`` are ``cli``.

Bags are rosbag2 format version 9 (what Jazzy's ``ros2 bag`` writes), MCAP or SQLite 3
storage, with message definitions from the ROS 2 Jazzy type store.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Sequence
from functools import cache
from typing import Final

from ispace_common.msg_types import import_message_type
from rosbags.rosbag2 import StoragePlugin
from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.store import Typestore

BAG_VERSION: Final = 9  # rosbag2 metadata format written by Jazzy
STORAGES = {'mcap': StoragePlugin.MCAP, 'sqlite3': StoragePlugin.SQLITE3}


class BagError(Exception):
    """A bag that cannot be written or read (exists, truncated, corrupt, unknown type)."""


@cache
def typestore() -> Typestore:
    """The ROS 2 Jazzy type store (message definitions and type hashes)."""
    return get_typestore(Stores.ROS2_JAZZY)


def known_type(msgtype: str) -> bool:
    """Whether the type store has a definition for ``'pkg/msg/Type'``."""
    return msgtype in typestore().fielddefs


def import_message_class(msgtype: str) -> type:
    """The rclpy message class for ``'pkg/msg/Type'``.

    :raises BagError: when the name is malformed or the type's package is not installed.
    """
    try:
        return import_message_type(msgtype)
    except LookupError as exc:
        raise BagError(str(exc)) from exc


def absolute_topic(name: str) -> str:
    """``name`` with a leading slash (bag topics are fully qualified)."""
    return name if name.startswith('/') else '/' + name


def compile_patterns(patterns: Sequence[str]) -> list[re.Pattern[str]]:
    """The regular expressions of ``--exclude``.

    :raises BagError: naming a pattern that does not compile.
    """
    out = []
    for p in patterns:
        try:
            out.append(re.compile(p))
        except re.error as exc:
            raise BagError(f'bad regular expression {p!r}: {exc}') from exc
    return out


def choose_topics(names: Iterable[str], *, topics: Iterable[str] | None = None,
                  exclude: Sequence[str] = ()) -> list[str]:
    """The names kept by ``--topics`` and ``--exclude``.

    :param topics: exact names, made absolute; ``None`` keeps all.
    :param exclude: regular expressions; a name any of them matches anywhere is dropped.
    """
    wanted = None if topics is None else {absolute_topic(t) for t in topics}
    patterns = compile_patterns(exclude)
    return [n for n in names
            if (wanted is None or n in wanted) and not any(p.search(n) for p in patterns)]
