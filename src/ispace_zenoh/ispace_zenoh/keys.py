"""Zenoh key expressions of the linked topics: ``ispace/<site>/<ugv>/<topic>``, and back.

``topic`` is the ROS topic without the UGV's namespace, its slashes kept (``/ugv0/cmd_vel``
of UGV ``ugv0`` is ``cmd_vel``; a root topic such as ``/camera/image_raw`` keeps its whole
name), so the same ROS names give the same keys on both sides of a link, whichever
namespace each side's bridge runs in. Names are checked before a key is made: a site name
is also the common name of the site's certificate (letters, digits, ``_.-``), a UGV name is
a ROS namespace token, and a topic is ROS name tokens joined by ``/``; none can hold a
Zenoh wildcard (``*``, ``$``) or a reserved ``@`` chunk, so every key made here is one
concrete resource.
"""

from __future__ import annotations

import re
from typing import NamedTuple

PREFIX = 'ispace'

_SITE = re.compile(r'[A-Za-z0-9][A-Za-z0-9_.-]{0,62}')
_UGV = re.compile(r'[A-Za-z][A-Za-z0-9_]{0,62}')
_TOKEN = r'[A-Za-z_][A-Za-z0-9_]*'
_TOPIC = re.compile(rf'{_TOKEN}(/{_TOKEN})*')
MAX_TOPIC = 255  # characters of a topic in a key


class LinkKeyError(ValueError):
    """A name or key expression that is not one of the link's keys."""


class LinkKey(NamedTuple):
    """The three parts of a link key."""

    site: str
    ugv: str
    topic: str


def check_site(name: str) -> str:
    """``name`` if it is a usable site name, else :class:`LinkKeyError`."""
    if not _SITE.fullmatch(name):
        raise LinkKeyError(f'bad site name {name!r}: 1-63 letters, digits and _.-, '
                        'starting with a letter or digit')
    return name


def check_ugv(name: str) -> str:
    """``name`` if it is a usable UGV name (a ROS namespace token), else :class:`LinkKeyError`."""
    if not _UGV.fullmatch(name):
        raise LinkKeyError(f'bad UGV name {name!r}: 1-63 letters, digits and _, '
                        'starting with a letter')
    return name


def check_topic(topic: str) -> str:
    """``topic`` if it is a key's topic part (``camera/image_raw``), else :class:`LinkKeyError`."""
    if len(topic) > MAX_TOPIC or not _TOPIC.fullmatch(topic):
        raise LinkKeyError(f'bad topic {topic!r}: ROS name tokens joined by "/", no leading or '
                        f'trailing "/", at most {MAX_TOPIC} characters')
    return topic


def key_topic(ros_topic: str, ugv: str) -> str:
    """The key's topic part of a fully qualified ROS topic of UGV ``ugv``.

    ``/ugv0/cmd_vel`` -> ``cmd_vel`` and ``/camera/image_raw`` -> ``camera/image_raw``.

    :raises LinkKeyError: the name is not absolute, or what remains is not a topic.
    """
    check_ugv(ugv)
    if not ros_topic.startswith('/'):
        raise LinkKeyError(f'{ros_topic!r} is not a fully qualified topic name')
    own = f'/{ugv}/'
    rest = ros_topic[len(own):] if ros_topic.startswith(own) else ros_topic[1:]
    return check_topic(rest)


def key_expr(site: str, ugv: str, topic: str) -> str:
    """The key of ``topic`` (a key's topic part) of UGV ``ugv`` at ``site``."""
    return f'{PREFIX}/{check_site(site)}/{check_ugv(ugv)}/{check_topic(topic)}'


def parse_key(key: str) -> LinkKey:
    """The site, UGV and topic of a key made by :func:`key_expr`.

    :raises LinkKeyError: another prefix, a part missing or not a valid name.
    """
    parts = key.split('/', 3)
    if len(parts) != 4 or parts[0] != PREFIX:
        raise LinkKeyError(f'{key!r} is not {PREFIX}/<site>/<ugv>/<topic>')
    _, site, ugv, topic = parts
    return LinkKey(check_site(site), check_ugv(ugv), check_topic(topic))


def ugv_keys(site: str, ugv: str) -> str:
    """The key expression of every linked topic of one UGV (``ispace/<site>/<ugv>/**``)."""
    return f'{PREFIX}/{check_site(site)}/{check_ugv(ugv)}/**'
