"""The bridge's parameters and the :class:`BridgeSettings` their values make.

Lists (topics, endpoints, names) are strings of comma-separated items, so a launch file, a
parameter file and ``-p outgoing:=a,b`` all write them the same way. A topic item may carry
its message type, ``TOPIC=pkg/msg/Type``: every incoming topic must (the bridge republishes
the type it is configured with, never the one a far end claims); an outgoing one may (then
only publishers of that type are bridged). Every parameter is read only: a bridge is
configured once, at start.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from ispace_common.msg_types import check_type_name
from ispace_common.params import Param, ParameterError

from ispace_zenoh.certs import check_name
from ispace_zenoh.keys import LinkKeyError, check_site, check_ugv, key_expr, key_topic
from ispace_zenoh.session import MODES, check_endpoint

# [bytes] of one incoming sample at most, by default: a raw 1280 x 960 bgr8 frame (3.7 MB)
# and a 2 x 2 camera array's tiled frame pass with room to spare.
MAX_SAMPLE_BYTES = 8 * 1024 * 1024


def split_list(text: str) -> tuple[str, ...]:
    """The items of a comma-separated list (blanks around items and empty items dropped)."""
    return tuple(item.strip() for item in text.split(',') if item.strip())


def _passes(check: Callable[[str], object], *, each: bool = False) -> Callable[[str], bool]:
    """A parameter check: ``check`` (raising ValueError) accepts the value (or ``each`` item)."""
    def ok(value: str) -> bool:
        try:
            for item in split_list(value) if each else (value,):
                check(item)
        except ValueError:
            return False
        return True
    return ok


PARAMS = (
    Param('site', 'site', "the site's name: the second part of every key (ispace/<site>/...)",
          check=_passes(check_site),
          check_text='letters, digits and _.-', read_only=True),
    Param('ugv', '', "the UGV's name, the third part of every key; '': the last part of the "
          "node's namespace", check=lambda v: v == '' or _passes(check_ugv)(v),
          check_text="'' or letters, digits and _", read_only=True),
    Param('outgoing', '', 'ROS topics put on Zenoh (comma-separated; relative names are in '
          "the node's namespace; TOPIC=pkg/msg/Type bridges only publishers of that type)",
          read_only=True),
    Param('incoming', '', 'ROS topics republished from Zenoh, each TOPIC=pkg/msg/Type: the '
          'type republished (comma-separated; names as outgoing)', read_only=True),
    Param('mode', 'peer', 'Zenoh mode: peer (talks to peers and routers) or client (of one '
          'router)', choices=MODES, read_only=True),
    Param('listen', '', 'Zenoh endpoints to listen on, e.g. tcp/0.0.0.0:7447 (comma-separated; '
          "'': none)", check=_passes(check_endpoint, each=True), check_text='proto/address items',
          read_only=True),
    Param('connect', '', 'Zenoh endpoints to connect to, e.g. tcp/nc.example:7447 '
          "(comma-separated; '': none)", check=_passes(check_endpoint, each=True),
          check_text='proto/address items', read_only=True),
    Param('tls_dir', '', "directory of `ispace certs` files: TLS with mutual authentication "
          "(every endpoint tls/...); '': plain TCP", read_only=True),
    Param('tls_name', '', "this end's certificate in tls_dir (<name>.pem, <name>.key); '': "
          "the folder's one certificate", read_only=True),
    Param('peer_names', '', 'certificate names of the far ends (the NC for a site, the site '
          'for an NC, a router) that may send on the incoming keys and are sent the outgoing '
          'ones (comma-separated); required with tls_dir, any other name gets nothing',
          check=_passes(check_name, each=True), check_text='names of letters, digits, _.-',
          read_only=True),
    Param('max_sample_bytes', MAX_SAMPLE_BYTES, 'bytes of one incoming sample at most; a '
          'larger one is dropped by Zenoh as it arrives (counted under too_large when it '
          'gets through whole)', low=1024, high=256 * 1024 * 1024, read_only=True),
)


@dataclass(frozen=True)
class BridgeSettings:
    """A bridge's checked settings.

    :param outgoing: fully qualified ROS topic -> its key.
    :param incoming: key -> fully qualified ROS topic.
    :param types: fully qualified ROS topic -> its message type (every incoming topic).
    """

    site: str
    ugv: str
    outgoing: dict[str, str]
    incoming: dict[str, str]
    types: dict[str, str]
    mode: str
    listen: tuple[str, ...]
    connect: tuple[str, ...]
    tls_dir: str
    tls_name: str
    peer_names: tuple[str, ...]
    max_sample_bytes: int


def bridge_settings(values: Mapping[str, Any], *, namespace: str,
                    resolve: Callable[[str], str]) -> BridgeSettings:
    """The settings from parameter values.

    :param namespace: the node's namespace (``/ugv0``), for an empty ``ugv``.
    :param resolve: the node's ``resolve_topic_name`` (relative names -> fully qualified).
    :raises ParameterError: naming the parameter of the first bad value or combination.
    """
    ugv = values['ugv'] or namespace.rstrip('/').rsplit('/', 1)[-1]
    if not ugv:
        raise ParameterError("parameter 'ugv': empty and the node is in the root namespace")
    try:
        check_ugv(ugv)
    except LinkKeyError as exc:
        raise ParameterError(f"parameter 'ugv': {exc} (from the namespace {namespace!r})") \
            from exc
    site = values['site']
    keyed: dict[str, dict[str, str]] = {}
    types: dict[str, str] = {}
    for name in ('outgoing', 'incoming'):
        keyed[name] = {}
        for item in split_list(values[name]):
            name_part, _, msgtype = (part.strip() for part in item.partition('='))
            try:
                topic = resolve(name_part)
                key = key_expr(site, ugv, key_topic(topic, ugv))
                if msgtype:
                    check_type_name(msgtype)
            except Exception as exc:  # LinkKeyError, LookupError, rclpy's invalid names
                raise ParameterError(f'parameter {name!r}: {item!r}: {exc}') from exc
            if msgtype:
                types[topic] = msgtype
            elif name == 'incoming':
                raise ParameterError(f"parameter 'incoming': {item!r} has no type: write "
                                     'TOPIC=pkg/msg/Type (the type republished)')
            if key in keyed[name].values():
                raise ParameterError(f'parameter {name!r}: {item!r} makes the key {key} of '
                                     'another item')
            keyed[name][topic] = key
    both = set(keyed['outgoing'].values()) & set(keyed['incoming'].values())
    if both:
        raise ParameterError(f"parameter 'incoming': {sorted(both)} also outgoing: the bridge "
                             'would feed itself')
    if not keyed['outgoing'] and not keyed['incoming']:
        raise ParameterError("parameters 'outgoing', 'incoming': both empty, nothing to bridge")
    peers = split_list(values['peer_names'])
    if values['tls_dir'] and not peers:
        raise ParameterError("parameter 'peer_names': empty with tls_dir: name the far ends' "
                             'certificates (no other name may exchange a sample)')
    return BridgeSettings(
        site=site, ugv=ugv, outgoing=keyed['outgoing'],
        incoming={k: t for t, k in keyed['incoming'].items()}, types=types,
        mode=values['mode'], listen=split_list(values['listen']),
        connect=split_list(values['connect']), tls_dir=values['tls_dir'],
        tls_name=values['tls_name'], peer_names=peers,
        max_sample_bytes=int(values['max_sample_bytes']))
