"""The one timing rule: what follows from the links, in a run, after a parameter file, live."""

from __future__ import annotations

from pathlib import Path

import pytest
from ispace_bringup.config import RunConfig, prepare_world
from ispace_bringup.run_parameters import node_parameters, run_links
from ispace_bringup.timing import (
    COMMAND_COPIES,
    MAX_COMMAND_AGE,
    PLAYOUT_MARGIN,
    STALE_FRAMES,
    STALE_MARGIN,
    Commanding,
    Link,
    Links,
    derived_parameters,
    max_command_age,
    playout,
    pose_timeout,
)

STAMPED = Commanding(stamped=True, camera_rate=10.0)


def test_the_rule_on_one_robot() -> None:
    links = Links(Link(0.4, 0.05, 0.1), Link(0.2, 0.02))
    assert links.loop == pytest.approx(0.67) and links.lossy
    assert playout([links], STAMPED) == pytest.approx(0.67 + PLAYOUT_MARGIN)
    assert playout([links], Commanding(False, 10.0)) == 0.0  # applied on arrival
    assert playout([links], Commanding(True, 10.0, command_latency=2.0)) == 2.0
    assert max_command_age([links], STAMPED) == MAX_COMMAND_AGE
    assert max_command_age([links], Commanding(False, 10.0)) == pytest.approx(
        MAX_COMMAND_AGE + 0.67)  # due at its stamp: the loop is added
    assert pose_timeout(links, STAMPED) == pytest.approx(0.45 + STALE_FRAMES / 10 + STALE_MARGIN)
    with pytest.raises(ValueError, match='camera rate'):
        pose_timeout(links, Commanding(True, 0.0))
    none = Links(Link(0.0), Link(0.0))
    assert playout([none], STAMPED) == 0.0 and max_command_age([none], STAMPED) == \
        MAX_COMMAND_AGE


def test_the_worst_robot_sets_the_shared_playout_each_control_its_own_timeouts() -> None:
    links = {'ugv0': Links(Link(0.1), Link(0.1)), 'ugv1': Links(Link(0.9, 0.1, 0.05), Link(0.2))}
    got = derived_parameters(links, STAMPED)
    assert set(got) == {'/ugv0/control', '/ugv1/control', '/sim'}
    assert got['/sim']['command_latency'] == pytest.approx(1.2 + PLAYOUT_MARGIN)
    assert got['/ugv0/control']['command_latency'] == got['/sim']['command_latency']
    assert got['/ugv0/control']['pose_timeout'] == round(0.1 + 0.3 + STALE_MARGIN, 3)
    assert got['/ugv1/control']['pose_timeout'] == round(1.0 + 0.3 + STALE_MARGIN, 3)
    assert got['/ugv1/control']['field_timeout'] == round(1.0 + 0.3 + 2 * STALE_MARGIN, 3)
    assert got['/ugv1/control']['downlink_delay'] == 0.2
    assert got['/ugv0/control']['command_copies'] == 1
    assert got['/ugv1/control']['command_copies'] == COMMAND_COPIES  # a lossy uplink
    plain = derived_parameters(links, Commanding(False, 10.0))
    assert 'command_latency' not in plain['/ugv0/control']
    assert plain['/sim']['command_latency'] == 0.0


def test_the_run_options_give_what_the_rule_gives_bit_for_bit() -> None:
    # the lockstep runs' trajectories depend on these values to the last bit
    for up, down, jitter in ((0.15, 0.15, 0.0), (0.6, 0.6, 0.2), (0.3, 0.1, 0.05)):
        config = RunConfig(uplink_delay=up, downlink_delay=down, jitter=jitter, loss=0.1)
        assert config.playout() == up + down + 2 * jitter + PLAYOUT_MARGIN
        assert config.pose_timeout() == up + jitter + STALE_FRAMES / config.camera_hz + \
            STALE_MARGIN
        plain = RunConfig(uplink_delay=up, downlink_delay=down, jitter=jitter,
                          stamped_commands=False)
        assert plain.max_command_age() == MAX_COMMAND_AGE + up + down + 2 * jitter


def _params(tmp_path: Path, config: RunConfig) -> dict[str, dict[str, object]]:
    _, world_file = prepare_world(config, tmp_path)
    return node_parameters(config, world_file)


def test_a_link_given_its_own_delay_by_a_parameter_file_is_followed(tmp_path: Path) -> None:
    file = tmp_path / 'p.yaml'
    file.write_text('/ugv0/uplink:\n  ros__parameters:\n    delay: 0.8\n    jitter: 0.1\n'
                    '/ugv0/downlink:\n  ros__parameters:\n    delay: 0.3\n    loss: 0.2\n')
    config = RunConfig(params_file=file, uplink_delay=0.1, downlink_delay=0.1)
    params = _params(tmp_path, config)
    links = run_links(params, ['ugv0'])['ugv0']
    assert links == Links(Link(0.8, 0.1, 0.0), Link(0.3, 0.0, 0.2))
    control, sim = params['/ugv0/control'], params['/sim']
    assert control['downlink_delay'] == 0.3  # not --delay's 0.1
    assert control['pose_timeout'] == round(0.9 + STALE_FRAMES / config.camera_hz
                                            + STALE_MARGIN, 3)
    assert control['field_timeout'] == round(control['pose_timeout'] + STALE_MARGIN, 3)
    assert sim['command_latency'] == control['command_latency'] == pytest.approx(
        0.8 + 0.3 + 0.1 + PLAYOUT_MARGIN)
    assert control['command_copies'] == COMMAND_COPIES  # the file made the downlink lossy
    # what a file sets itself stays; the run-owned playout still follows the links
    file.write_text(file.read_text() + '/ugv0/control:\n  ros__parameters:\n'
                    '    pose_timeout: 5.0\n')
    (tmp_path / 'b').mkdir()
    again = _params(tmp_path / 'b', config)
    assert again['/ugv0/control']['pose_timeout'] == 5.0
    assert again['/ugv0/control']['field_timeout'] == control['field_timeout']


def test_without_a_file_the_rule_leaves_the_run_s_parameters_as_they_were(
        tmp_path: Path) -> None:
    config = RunConfig(uplink_delay=0.6, downlink_delay=0.6, jitter=0.2, loss=0.1)
    params = _params(tmp_path, config)
    derived = derived_parameters(run_links(params, ['ugv0']), config.commanding())
    for fqn, values in derived.items():
        for name, value in values.items():
            if name in params[fqn]:
                assert params[fqn][name] == value, (fqn, name)
