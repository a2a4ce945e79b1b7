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

from typing import Any, NamedTuple

from ispace_bringup.graph import GRAPH, RUN_OUTPUTS, Placed, topic_name

from ispace_zenoh.keys import check_site, check_ugv
from ispace_zenoh.session import check_endpoint

CLOCK = '/clock'


class Crossing(NamedTuple):
    """The fully qualified ROS topics of one UGV that go up and come down."""

    uplink: tuple[str, ...]  # site -> NC
    downlink: tuple[str, ...]  # NC -> site


def crossing(robot: str, *, transport: str = 'compressed', clock: bool = True) -> Crossing:
    """The topics of ``robot`` that cross the link (``transport``: what the uplink carries).

    :param clock: ``/clock`` goes up (the NC follows the simulator's time).
    """
    check_ugv(robot)
    site = [Placed(e, None) for e in GRAPH if e.scope == 'site']
    nc = [Placed(e, robot) for e in GRAPH if e.scope == 'ugv']

    def topics(placed: list[Placed], side: Any) -> set[str]:
        return {t for p in placed for t in p.topics(side, robots=[robot], transport=transport)}

    site_out = topics(site, 'outputs') | {topic_name(RUN_OUTPUTS['goal_pose'], robot=robot)}
    nc_in = topics(nc, 'inputs') | {topic_name(RUN_OUTPUTS['goal_pose'], robot=robot)}
    up = (site_out & nc_in) - {CLOCK}
    down = topics(nc, 'outputs') & topics(site, 'inputs')
    return Crossing(((CLOCK,) if clock else ()) + tuple(sorted(up)), tuple(sorted(down)))


def bridge_parameters(site: str, robot: str, *, endpoint: str, transport: str = 'compressed',
                      clock: bool = True, tls_dir: str = '', nc_name: str = 'nc',
                      ) -> dict[str, dict[str, Any]]:
    """The ``zenoh_bridge`` parameters of the site side and the NC side of one UGV.

    :param endpoint: where the NC listens and the site connects (``tcp/HOST:PORT``, or
        ``tls/HOST:PORT`` with ``tls_dir``).
    :param nc_name: the NC's certificate name in ``tls_dir`` (the site's is ``site``).
    :returns: ``{'site': {...}, 'nc': {...}}``.
    """
    check_site(site)
    check_endpoint(endpoint)
    link = crossing(robot, transport=transport, clock=clock)
    up, down = ','.join(link.uplink), ','.join(link.downlink)
    common = {'site': site, 'ugv': robot, 'mode': 'peer', 'tls_dir': tls_dir}
    return {
        'site': {**common, 'outgoing': up, 'incoming': down, 'listen': '', 'connect': endpoint,
                 'tls_name': site},
        'nc': {**common, 'outgoing': down, 'incoming': up, 'listen': endpoint, 'connect': '',
               'tls_name': nc_name},
    }
