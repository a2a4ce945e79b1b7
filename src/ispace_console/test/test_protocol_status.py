"""Client requests parsed or refused, binary frames, the hub, and the status derivation."""

from __future__ import annotations

import json
import threading

import pytest
from ispace_console.hub import Hub, Requests
from ispace_console.protocol import (
    GoalRequest,
    LinkRequest,
    Refusal,
    StopRequest,
    pack_binary,
    parse_request,
    unpack_binary,
)
from ispace_console.status import RobotFacts, SpeedMeter, derive_status

ROBOTS = ('ugv0', 'ugv1')
LIMITS = {'delay': (0.0, 3600.0), 'jitter': (0.0, 3600.0), 'loss': (0.0, 1.0)}


def parse(msg: object) -> object:
    return parse_request(msg if isinstance(msg, str) else json.dumps(msg), ROBOTS, LIMITS)


def test_good_requests_parse() -> None:
    assert parse({'type': 'goal', 'robot': 'ugv1', 'u': 0.5, 'v': 1}) == GoalRequest(
        'ugv1', 0.5, 1.0, True)
    assert parse({'type': 'goal', 'robot': 'ugv0', 'x': 2, 'y': 1.5}) == GoalRequest(
        'ugv0', 2.0, 1.5, False)
    assert parse({'type': 'link', 'robot': 'all', 'delay': 0.3}) == LinkRequest(
        ROBOTS, ('uplink', 'downlink'), {'delay': 0.3})
    assert parse({'type': 'link', 'robot': 'ugv1', 'link': 'downlink', 'loss': 0.1,
                  'jitter': 0}) == LinkRequest(('ugv1',), ('downlink',),
                                               {'jitter': 0.0, 'loss': 0.1})
    assert parse({'type': 'stop', 'hold': False}) == StopRequest(False)


@pytest.mark.parametrize(('msg', 'kind', 'words'), [
    ('{"type": "goal", ', 'message', 'not JSON'),
    ('[1, 2]', 'message', 'object'),
    ({'type': 'dance'}, 'message', 'unknown message type'),
    ({'robot': 'ugv0'}, 'message', 'unknown message type'),
    ({'type': 'goal', 'robot': 'ugv9', 'u': 0.5, 'v': 0.5}, 'goal', 'unknown robot'),
    ({'type': 'goal', 'robot': 'ugv0'}, 'goal', 'needs'),
    ({'type': 'goal', 'robot': 'ugv0', 'u': 0.5}, 'goal', 'lacks v'),
    ({'type': 'goal', 'robot': 'ugv0', 'u': '0.5', 'v': 0.5}, 'goal', 'number'),
    ({'type': 'goal', 'robot': 'ugv0', 'x': True, 'y': 0.5}, 'goal', 'number'),
    ('{"type": "goal", "robot": "ugv0", "x": NaN, "y": 1}', 'goal', 'finite'),
    ({'type': 'link', 'robot': 'ugv0', 'delay': 'slow'}, 'link', 'number'),
    ({'type': 'link', 'robot': 'ugv0', 'delay': -0.1}, 'link', 'out of range'),
    ({'type': 'link', 'robot': 'ugv0', 'loss': 1.5}, 'link', 'out of range'),
    ({'type': 'link', 'robot': 'ugv0', 'link': 'sideways', 'loss': 0.1}, 'link', 'uplink'),
    ({'type': 'link', 'robot': 'ugv0'}, 'link', 'needs'),
    ({'type': 'link', 'robot': 'everyone', 'delay': 0.1}, 'link', 'unknown robot'),
    ({'type': 'stop', 'hold': 'yes'}, 'stop', 'true or false'),
    ('x' * 5000, 'message', 'bytes'),
])
def test_bad_requests_are_refused_with_a_reason(msg: object, kind: str, words: str) -> None:
    out = parse(msg)
    assert isinstance(out, Refusal), out
    assert out.request == kind and words in out.message
    assert out.as_json()['type'] == 'refused'


def test_binary_messages_round_trip() -> None:
    header = {'kind': 'frame', 'robot': 'ugv0', 'seq': 3, 'mime': 'image/jpeg'}
    data = pack_binary(header, b'\xff\xd8jpeg')
    assert int.from_bytes(data[:4], 'big') == len(json.dumps(header, separators=(',', ':')))
    assert unpack_binary(data) == (header, b'\xff\xd8jpeg')
    with pytest.raises(ValueError):
        unpack_binary(data[:10])


def test_the_hub_converts_once_per_version_and_notifies() -> None:
    hub = Hub()
    calls: list[int] = []
    notified = threading.Event()
    remove = hub.listen(notified.set)
    assert hub.get('k') is None
    assert hub.put('k', 2, convert=lambda v: calls.append(v) or v * 10) == 1
    assert notified.is_set()
    assert hub.get('k') == (1, 20) and hub.get('k') == (1, 20) and calls == [2]
    assert hub.put('k', 3, convert=lambda v: v * 10) == 2 and hub.get('k') == (2, 30)
    assert hub.versions() == {'k': 2}
    remove()
    notified.clear()
    hub.put('j', 'raw')
    assert not notified.is_set() and hub.get('j') == (1, 'raw')


def test_requests_reach_the_drainer_with_their_futures() -> None:
    woken = []
    reqs = Requests(wake=lambda: woken.append(1))
    fut = reqs.submit(StopRequest(True))
    assert woken == [1]
    [(req, f)] = reqs.drain()
    assert req == StopRequest(True) and f is fut and reqs.drain() == []
    f.set_result({'type': 'ack'})
    assert fut.result(timeout=1) == {'type': 'ack'}


def facts(**kw: object) -> RobotFacts:
    base = dict(pose_age=0.1, goal=(1.0, 1.0), reachable=True, hold=False, pose=(0.0, 0.0))
    base.update(kw)
    return RobotFacts(**base)  # type: ignore[arg-type]


def test_status_precedence() -> None:
    def status(**kw: object) -> str:
        return derive_status(facts(**kw), arrive_radius=0.1, pose_timeout=2.0)

    assert status() == 'driving'
    assert status(pose=(0.95, 1.05)) == 'arrived'
    assert status(reachable=False) == 'unreachable'
    assert status(reachable=None) == 'driving'
    assert status(goal=None) == 'idle'
    assert status(pose=None, pose_age=None) == 'no_pose'
    assert status(pose_age=3.0) == 'no_pose'
    assert status(hold=True, pose=None) == 'stopped'


def test_speed_meter() -> None:
    meter = SpeedMeter(window=0.4)
    assert meter.speed == 0.0
    for i in range(20):
        meter.add(i * 0.1, 0.05 * i, 0.0)  # 0.5 m/s
    assert meter.speed == pytest.approx(0.5)
    meter.add(0.0, 0.0, 0.0)  # a clock reset starts again
    assert meter.speed == 0.0


def test_link_measures_are_the_relays_recent_figures() -> None:
    from ispace_console.robot_state import RobotState

    s = RobotState('ugv0')
    s.on_diagnostics('uplink', {'in': '40', 'recent_delay_p50': '0.301500',
                                'recent_loss': '0.250000', 'delay_p50': '0.010000'})
    up = s.as_json(0.0)['links']['uplink']
    assert (up['measured_delay_ms'], up['measured_loss']) == (301.5, 0.25)
    # an empty window (nothing came lately) shows as unknown, junk is ignored
    s.on_diagnostics('uplink', {'recent_delay_p50': '', 'recent_loss': 'nan'})
    up = s.as_json(0.0)['links']['uplink']
    assert (up['measured_delay_ms'], up['measured_loss']) == (None, None)
    s.on_diagnostics('downlink', {'in': '3'})  # an older relay without the recent keys
    assert s.as_json(0.0)['links']['downlink']['measured_delay_ms'] is None
