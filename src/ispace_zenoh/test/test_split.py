"""What crosses a split link, read off the graph table, and the two bridges' parameters."""

from __future__ import annotations

import pytest
from ispace_bringup.entries import Placed
from ispace_bringup.graph import GRAPH
from ispace_common.params import ParameterError
from ispace_zenoh.parameters import PARAMS, bridge_settings, split_list
from ispace_zenoh.session import session_settings
from ispace_zenoh.split import bridge_parameters, crossing, parse_routes, router_grants
from ispace_zenoh.tls import merge


def test_the_camera_stream_goes_up_and_the_command_comes_down() -> None:
    link = crossing('ugv0')
    assert link.uplink == ('/clock', '/camera/image_raw/compressed', '/ugv0/goal_pose')
    assert link.downlink == ('/ugv0/cmd_vel',)
    raw = crossing('ugv3', transport='raw', clock=False)
    assert raw.uplink == ('/camera/image_raw', '/ugv3/goal_pose')
    assert raw.downlink == ('/ugv3/cmd_vel',)


def test_nothing_else_the_nc_takes_comes_from_the_site() -> None:
    # the NC's inputs are its own nodes' outputs, or cross the link
    nc = [Placed(e, 'ugv0') for e in GRAPH if e.scope == 'ugv']
    made = {t for p in nc for t in p.topics('outputs', robots=['ugv0'], transport='compressed')}
    taken = {t for p in nc for t in p.topics('inputs', robots=['ugv0'], transport='compressed')}
    assert taken - made - set(crossing('ugv0').uplink) == set()


def test_the_two_sides_mirror_each_other() -> None:
    sides = bridge_parameters('lab', 'ugv0', endpoint='tcp/127.0.0.1:7447')
    site, nc = sides['site'], sides['nc']
    assert site['outgoing'] == nc['incoming'] and site['incoming'] == nc['outgoing']
    assert site['connect'] == nc['listen'] == 'tcp/127.0.0.1:7447'
    assert not site['listen'] and not nc['connect']
    names = {p.name for p in PARAMS}
    for values in sides.values():
        assert set(values) <= names
        settings = bridge_settings({**{p.name: p.default for p in PARAMS}, **values},
                                   namespace='/', resolve=lambda t: t)
        assert settings.ugv == 'ugv0'
    with pytest.raises(ValueError, match='site'):
        bridge_parameters('a/b', 'ugv0', endpoint='tcp/127.0.0.1:7447')


def test_each_side_republishes_the_graph_s_types_and_takes_only_the_other_s_name() -> None:
    sides = bridge_parameters('lab', 'ugv0', endpoint='tls/nc.example:7447', stamped=True,
                              site_tls='/c/lab', nc_tls='/c/nc-1', nc_name='nc-1')
    site, nc = sides['site'], sides['nc']
    assert nc['incoming'].split(',') == [
        '/clock=rosgraph_msgs/msg/Clock',
        '/camera/image_raw/compressed=sensor_msgs/msg/CompressedImage',
        '/ugv0/goal_pose=geometry_msgs/msg/PoseStamped']
    assert site['incoming'] == '/ugv0/cmd_vel=geometry_msgs/msg/TwistStamped'
    # each its own folder's one certificate, taking the far end's name only
    assert (site['tls_dir'], site['tls_name'], site['peer_names']) == ('/c/lab', '', 'nc-1')
    assert (nc['tls_dir'], nc['tls_name'], nc['peer_names']) == ('/c/nc-1', '', 'lab')
    via = bridge_parameters('lab', 'ugv0', endpoint='tls/r:7447', site_tls='/c/lab',
                            nc_tls='/c/nc', router='hub')
    assert via['site']['peer_names'] == 'nc,hub' and via['nc']['peer_names'] == 'lab,hub'


def test_routes_and_the_router_s_grants() -> None:
    routes = parse_routes(['nc-a=lab/ugv0,lab/ugv1', 'nc-b=yard/ugv0'])
    assert routes == {'nc-a': [('lab', 'ugv0'), ('lab', 'ugv1')], 'nc-b': [('yard', 'ugv0')]}
    grants = {g.name: g for g in merge(router_grants(routes))}
    assert set(grants) == {'nc-a', 'nc-b', 'lab', 'yard'}
    assert 'ispace/lab/ugv1/cmd_vel' in grants['lab'].send
    assert 'ispace/lab/ugv1/cmd_vel' in grants['nc-a'].receive
    assert 'ispace/lab/ugv0/camera/image_raw/compressed' in grants['lab'].receive
    assert 'ispace/lab/ugv0/camera/image_raw' in grants['nc-a'].send  # either transport
    assert not any(k.startswith('ispace/lab/') for k in (*grants['nc-b'].receive,
                                                          *grants['yard'].send))
    assert not any('cmd_vel' in k for k in grants['lab'].receive)  # a site never commands
    for bad in (['nc'], ['nc=lab'], ['nc=lab/ugv0', 'other=lab/ugv0'], ['n/c=lab/ugv0']):
        with pytest.raises(ValueError):
            parse_routes(bad)


def test_lists_and_sessions() -> None:
    assert split_list(' a, b ,,c ') == ('a', 'b', 'c')
    settings = session_settings('peer', [], ['tcp/127.0.0.1:7447'])
    assert settings['listen/endpoints'] == []  # no listener on every interface
    assert settings['scouting/multicast/enabled'] is False
    assert settings['scouting/gossip/enabled'] is False
    for bad in [('router', ['tcp/h:1'], []), ('peer', [], []), ('client', ['tcp/h:1'], []),
                ('peer', ['127.0.0.1:7447'], [])]:
        with pytest.raises(ValueError):
            session_settings(*bad)


def test_an_empty_ugv_in_the_root_namespace_is_refused() -> None:
    values = {**{p.name: p.default for p in PARAMS}, 'outgoing': '/x'}
    with pytest.raises(ParameterError, match='ugv'):
        bridge_settings(values, namespace='/', resolve=lambda t: t)
    assert bridge_settings(values, namespace='/ugv2', resolve=lambda t: t).ugv == 'ugv2'


def test_each_robot_of_a_site_meets_its_nc_on_a_port_of_its_own() -> None:
    from ispace_zenoh.session import robot_endpoint

    assert robot_endpoint('tls/0.0.0.0:7447', 0) == 'tls/0.0.0.0:7447'
    assert robot_endpoint('tls/nc.example.org:7447', 3) == 'tls/nc.example.org:7450'
    assert robot_endpoint('tcp/[::1]:9000', 1) == 'tcp/[::1]:9001'
    for bad in ('tls/host', 'tls/host:port', 'host:7447', 'tls/host:65535'):
        with pytest.raises(ValueError):
            robot_endpoint(bad, 1)
