"""Which topics cross a split link, and the two bridges' parameters for one UGV.

Split, the site runs the graph table's site nodes (the simulator, the camera) and the
run's monitor (it reads the ground truth, which never goes to the NC); the NC runs the
robot's NC nodes, relays included. The topics that cross are read off the table
(:mod:`ispace_bringup.graph`): what a site node publishes and an NC node takes goes up
(the camera stream the uplink relay takes), what an NC node publishes and a site node
takes comes down (the robot's ``cmd_vel`` the downlink relay gives). Besides the table:
the monitor's goal goes up, and so does ``/clock`` when the NC follows sim time (every
node of a simulated run stamps and times with it). The NC listens and the site connects:
the site, often behind a NAT, opens the connection outwards.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import Any, NamedTuple

from ispace_bringup.entries import IMAGE_SUFFIX, Placed, topic_name
from ispace_bringup.graph import RUN_OUTPUTS, graph, topic_types

from ispace_zenoh.certs import check_name
from ispace_zenoh.keys import check_site, check_ugv, key_expr, key_topic
from ispace_zenoh.session import check_endpoint
from ispace_zenoh.tls import Grant

CLOCK = '/clock'


class Crossing(NamedTuple):
    """The fully qualified ROS topics of one UGV that go up and come down."""

    uplink: tuple[str, ...]  # site -> NC
    downlink: tuple[str, ...]  # NC -> site


def crossing(robot: str, *, transport: str = 'compressed', clock: bool = True,
             edge_at_site: bool = False) -> Crossing:
    """The topics of ``robot`` that cross the link (``transport``: what the uplink carries).

    :param clock: ``/clock`` goes up (the NC follows the simulator's time).
    :param edge_at_site: the table's ``--edge-at-site`` variant: perception runs at the site,
        so its encoded edge map, pose and other robots go up instead of the frames.
    """
    check_ugv(robot)
    entries = graph(edge_at_site=edge_at_site)
    site = [Placed(e, robot if e.per_robot else None) for e in entries if e.at_site]
    nc = [Placed(e, robot if e.per_robot else None) for e in entries if not e.at_site]

    def topics(placed: list[Placed], side: Any) -> set[str]:
        return {t for p in placed for t in p.topics(side, robots=[robot], transport=transport)}

    goal = topic_name(RUN_OUTPUTS['goal_pose'], robot=robot)
    site_out = topics(site, 'outputs') | {goal}
    nc_in = topics(nc, 'inputs') | {goal}
    up = (site_out & nc_in) - {CLOCK}
    down = (topics(nc, 'outputs') & topics(site, 'inputs')) - {goal}
    return Crossing(((CLOCK,) if clock else ()) + tuple(sorted(up)), tuple(sorted(down)))


def typed(topics: Iterable[str], robot: str, *, transport: str = 'compressed',
          stamped: bool = False) -> str:
    """``topics`` as a bridge's list, each item ``TOPIC=pkg/msg/Type`` (the graph's type).

    :raises KeyError: a topic the graph gives no type.
    """
    types = topic_types(robot, transport=transport, stamped=stamped)
    return ','.join(f'{t}={types[t]}' for t in topics)


def bridge_parameters(site: str, robot: str, *, endpoint: str, transport: str = 'compressed',
                      clock: bool = True, stamped: bool = False, site_tls: str = '',
                      nc_tls: str = '', nc_name: str = 'nc', router: str = '',
                      edge_at_site: bool = False) -> dict[str, dict[str, Any]]:
    """The ``zenoh_bridge`` parameters of the site side and the NC side of one UGV.

    :param endpoint: where the NC listens and the site connects (``tcp/HOST:PORT`` on
        loopback, or ``tls/HOST:PORT`` with the certificates).
    :param site_tls: the site's folder of ``ispace certs`` (``OUT/<site>``; '' plain).
    :param nc_tls: the NC's folder (``OUT/<nc_name>``; '' plain).
    :param nc_name: the NC's certificate name: the one the site's bridge takes.
    :param router: a router's certificate name both sides also take ('' none).
    :param stamped: commands are TwistStamped.
    :param edge_at_site: perception at the site (:func:`crossing`).
    :returns: ``{'site': {...}, 'nc': {...}}``.
    """
    check_site(site)
    check_endpoint(endpoint)
    check_name(nc_name)
    link = crossing(robot, transport=transport, clock=clock, edge_at_site=edge_at_site)
    up = typed(link.uplink, robot, transport=transport, stamped=stamped)
    down = typed(link.downlink, robot, transport=transport, stamped=stamped)
    via = [router] if router else []
    common = {'site': site, 'ugv': robot, 'mode': 'peer'}
    return {
        'site': {**common, 'outgoing': up, 'incoming': down, 'listen': '', 'connect': endpoint,
                 'tls_dir': site_tls, 'tls_name': '',
                 'peer_names': ','.join([nc_name, *via]) if site_tls else ''},
        'nc': {**common, 'outgoing': down, 'incoming': up, 'listen': endpoint, 'connect': '',
               'tls_dir': nc_tls, 'tls_name': '',
               'peer_names': ','.join([site, *via]) if nc_tls else ''},
    }


def link_keys(site: str, robot: str, *, clock: bool = True) -> tuple[list[str], list[str]]:
    """The keys of ``robot`` at ``site`` that go up and come down (either transport)."""
    up: set[str] = set()
    down: set[str] = set()
    for transport in IMAGE_SUFFIX:
        link = crossing(robot, transport=transport, clock=clock)
        up.update(key_expr(site, robot, key_topic(t, robot)) for t in link.uplink)
        down.update(key_expr(site, robot, key_topic(t, robot)) for t in link.downlink)
    return sorted(up), sorted(down)


def parse_routes(items: Sequence[str]) -> dict[str, list[tuple[str, str]]]:
    """``NC=SITE/UGV[,SITE/UGV...]`` items -> NC name -> its (site, UGV) pairs.

    :raises ValueError: a malformed item, a bad name, or a UGV served by two NCs.
    """
    routes: dict[str, list[tuple[str, str]]] = {}
    served: dict[tuple[str, str], str] = {}
    for item in items:
        nc, sep, pairs = item.partition('=')
        if not sep or not pairs:
            raise ValueError(f'route {item!r} is not NC=SITE/UGV[,SITE/UGV...]')
        check_name(nc)
        for pair in pairs.split(','):
            site, sep, ugv = pair.strip().partition('/')
            if not sep:
                raise ValueError(f'route {item!r}: {pair!r} is not SITE/UGV')
            key = (check_site(site), check_ugv(ugv))
            if served.setdefault(key, nc) != nc:
                raise ValueError(f'{site}/{ugv} is served by {served[key]} and {nc}')
            routes.setdefault(nc, []).append(key)
    return routes


def router_grants(routes: Mapping[str, Sequence[tuple[str, str]]]) -> list[Grant]:
    """A router's grants, by the NCs' routes (:func:`parse_routes`).

    Each site sends its UGVs' uplink keys and gets their downlink keys; the NC serving a
    UGV the reverse. The router only forwards: it sends nothing of its own.
    """
    grants = []
    for nc, pairs in routes.items():
        for site, ugv in pairs:
            up, down = link_keys(site, ugv)
            grants += [Grant(site, receive=tuple(up), send=tuple(down)),
                       Grant(nc, receive=tuple(down), send=tuple(up))]
    return grants


def in_ugv_namespace(robot: str, sides: dict[str, dict[str, Any]]) -> dict[str, str]:
    """Take the site's root topics into ``robot``'s namespace at the NC; what moved where.

    Several UGVs' bridges at one NC host each bring the site's one ``/clock`` and camera
    stream; republished on the root topic they would reach every UGV's nodes once per UGV.
    So the NC bridge of UGV ``ugv<k>`` republishes them in the UGV's namespace
    (``/ugv<k>/clock``, ``/ugv<k>/camera/image_raw/compressed``; the keys stay the site's:
    :func:`ispace_zenoh.keys.key_topic` drops the UGV's namespace). ``sides`` (of
    :func:`bridge_parameters`) is changed in place.

    :returns: root topic -> the topic it is taken on at the NC: the NC nodes of the UGV are
        remapped (``/clock``) or told (the uplink relay's ``input_topic``) accordingly.
    """
    own = f'/{robot}/'
    moved: dict[str, str] = {}
    items = []
    for item in sides['nc']['incoming'].split(','):
        topic, sep, msgtype = item.partition('=')
        if topic.startswith('/') and not topic.startswith(own):
            moved[topic] = f'/{robot}{topic}'
            topic = topic.lstrip('/')  # relative: in the bridge's (the UGV's) namespace
        items.append(f'{topic}{sep}{msgtype}')
    sides['nc']['incoming'] = ','.join(items)
    return moved
