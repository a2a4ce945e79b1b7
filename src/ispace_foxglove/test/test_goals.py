"""What a client may publish: goal_pose channels only, and goals the planner would take."""

from __future__ import annotations

import json
import math

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from ispace_common.validation import MAX_COORDINATE, InvalidInputError
from ispace_foxglove.goals import channel_refusal, checked_goal, goal_from_json, goal_from_object

from ispace_common import strategies

GOALS = {'/ugv0/goal_pose', '/ugv1/goal_pose'}
POSE = 'geometry_msgs/msg/PoseStamped'
SETTINGS = settings(max_examples=500, derandomize=True, deadline=None, database=None,
                    suppress_health_check=list(HealthCheck))
# The field names of a PoseStamped (and Foxglove's nsec), so that arbitrary values reach
# every field's check rather than stopping at "unknown field".
FIELDS = ('header', 'stamp', 'sec', 'nanosec', 'nsec', 'frame_id', 'pose', 'position',
          'orientation', 'x', 'y', 'z', 'w')
SCALARS = (st.none() | st.booleans() | st.integers() | strategies.floats(-1e6, 1e6)
           | st.floats() | st.sampled_from((10**400, -(10**400), 2**31, 2**64, 10**18))
           | st.text(max_size=6) | st.sampled_from(('map', '', 'odom')))
JSON_VALUES = st.recursive(
    SCALARS,
    lambda inner: st.lists(inner, max_size=4)
    | st.dictionaries(st.sampled_from(FIELDS) | st.text(max_size=4), inner, max_size=5),
    max_leaves=30)


@pytest.mark.parametrize(('topic', 'schema', 'encoding', 'reason'), [
    ('/ugv0/goal_pose', POSE, 'json', None),
    ('ugv1/goal_pose', 'geometry_msgs/PoseStamped', 'cdr', None),
    ('/ugv0/cmd_vel', 'geometry_msgs/msg/Twist', 'json', 'not_goal_pose'),
    ('/goal_pose', POSE, 'json', 'not_goal_pose'),
    ('/ugv9/goal_pose', POSE, 'json', 'not_goal_pose'),
    ('/ugv0/goal_pose', 'geometry_msgs/msg/Twist', 'json', 'wrong_schema'),
    ('/ugv0/goal_pose', POSE, 'protobuf', 'wrong_encoding'),
])
def test_channels(topic, schema, encoding, reason):
    refusal = channel_refusal(topic, schema, encoding, GOALS)
    assert (refusal[0] if refusal else None) == reason
    if refusal:
        assert '/' + topic.lstrip('/') in refusal[1]


def test_a_json_goal_takes_ros_defaults_and_foxglove_names():
    goal = goal_from_json(b'{"pose": {"position": {"x": 1, "y": 2.5}}}')
    assert (goal.x, goal.y, goal.z, goal.orientation) == (1.0, 2.5, 0.0, (0.0, 0.0, 0.0, 1.0))
    assert (goal.frame_id, goal.sec, goal.nanosec) == ('map', 0, 0)
    msg = {'header': {'stamp': {'sec': 3, 'nsec': 500}, 'frame_id': 'map'},
           'pose': {'orientation': {'z': 1.0, 'w': 0.0}}}
    goal = goal_from_json(json.dumps(msg).encode())
    assert (goal.sec, goal.nanosec, goal.orientation) == (3, 500, (0.0, 0.0, 1.0, 0.0))


@pytest.mark.parametrize(('data', 'reason'), [
    (b'', 'undecodable'),
    (b'\xff\xfe', 'undecodable'),
    (b'[1, 2]', 'undecodable'),
    (b'{"pose": {"position": {"x": NaN}}}', 'undecodable'),
    (b'{"pose": {"position": {"x": "1"}}}', 'undecodable'),
    (b'{"pose": {"position": {"x": true}}}', 'undecodable'),
    (b'{"pose": {"position": 3}}', 'undecodable'),
    (b'{"posse": {}}', 'undecodable'),
    (b'{"header": {"stamp": {"sec": 1.5}}}', 'undecodable'),
    (b'{"header": {"frame_id": "odom"}}', 'wrong_frame'),
    (b'{"pose": {"position": {"x": 1e300}}}', 'out_of_range'),
    (b'{"pose": {"orientation": {"w": 0}}}', 'bad_quaternion'),
    (b'{"header": {"stamp": {"nanosec": 1000000000}}}', 'bad_stamp'),
    (b'{"header": {"stamp": {"sec": 4294967296}}}', 'bad_stamp'),
    (b'{"pose": {"position": {"x": 1}}} ' + b' ' * 5000, 'undecodable'),
    (b'[' * 4000, 'undecodable'),
    (b'{"header": null}', 'undecodable'),
    (b'{"header": {"stamp": null}}', 'undecodable'),
    (b'{"header": {"stamp": 5}}', 'undecodable'),
    (b'{"pose": {"position": {"x": ' + b'9' * 400 + b'}}}', 'out_of_range'),
    (b'{"pose": {"orientation": {"w": -' + b'9' * 400 + b'}}}', 'out_of_range'),
    (b'{"header": {"stamp": {"sec": ' + b'9' * 400 + b'}}}', 'out_of_range'),
    (b'{"header": {"stamp": {"nsec": ' + b'9' * 4000 + b'}}}', 'out_of_range'),
    (b'{"pose": {"position": {"x": 1e400}}}', 'non_finite'),
    (b'{"header": {"stamp": {"nsec": 1, "nanosec": 2}}}', 'undecodable'),
])
def test_malformed_json_goals_are_refused(data, reason):
    with pytest.raises(InvalidInputError) as info:
        goal_from_json(data)
    assert info.value.reason == reason


def _is_checked(goal) -> bool:
    q = goal.orientation
    return (all(math.isfinite(v) and abs(v) <= MAX_COORDINATE for v in (goal.x, goal.y))
            and math.isfinite(goal.z) and abs(math.hypot(*q) - 1.0) < 1e-9
            and goal.frame_id == 'map' and -2**31 <= goal.sec < 2**31
            and 0 <= goal.nanosec < 10**9)


@SETTINGS
@given(st.binary(max_size=300))
def test_any_bytes_give_a_goal_or_a_refusal(data):
    try:
        goal = goal_from_json(data)
    except InvalidInputError:
        return
    assert _is_checked(goal)


@SETTINGS
@given(value=JSON_VALUES)
def test_any_json_value_gives_a_goal_or_a_refusal(value):
    """Every JSON value, as a decoded value and as the bytes of its JSON text."""
    for parse in (goal_from_object, lambda v: goal_from_json(json.dumps(v).encode())):
        try:
            goal = parse(value)
        except InvalidInputError as exc:
            assert exc.reason and len(str(exc)) < 1000
            continue
        assert _is_checked(goal)


@SETTINGS
@given(x=strategies.floats(-1e6, 1e6), y=strategies.floats(-1e6, 1e6),
       q=strategies.quaternions(), stamp=strategies.stamps(100.0),
       frame=st.sampled_from(strategies.FRAMES))
def test_structured_goals_are_taken_exactly_when_the_planner_would(x, y, q, stamp, frame):
    msg = {'header': {'frame_id': frame, 'stamp': {'sec': stamp[0], 'nanosec': stamp[1]}},
           'pose': {'position': {'x': x, 'y': y},
                    'orientation': dict(zip('xyzw', q, strict=True))}}
    try:
        goal = goal_from_object(msg)
    except InvalidInputError:
        return
    assert _is_checked(goal) and (goal.x, goal.y) == (x, y)


def test_checked_goal_normalises_the_quaternion_and_refuses_non_finite_z():
    goal = checked_goal(x=0.0, y=0.0, z=0.0, orientation=(0.0, 0.0, 0.0, 1.005), frame_id='',
                        sec=0, nanosec=0)
    assert goal.orientation[3] == pytest.approx(1.0) and goal.frame_id == 'map'
    with pytest.raises(InvalidInputError):
        checked_goal(x=0.0, y=0.0, z=math.nan, orientation=(0.0, 0.0, 0.0, 1.0),
                     frame_id='map', sec=0, nanosec=0)
