"""The monitor: the graph's topics into a RunState, obstacles at the planner's threshold."""

from __future__ import annotations

import array
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest
import rclpy
from geometry_msgs.msg import TwistStamped
from ispace_bringup.graph import place
from ispace_bringup.monitor import Monitor, monitor_node
from ispace_bringup.run_state import RunState
from ispace_common.qos import COMMAND_QOS, LATCHED_QOS, SENSOR_QOS
from ispace_common.testing import spin_until
from nav_msgs.msg import OccupancyGrid
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from sensor_msgs.msg import CompressedImage
from std_msgs.msg import Bool


@pytest.fixture
def ros() -> Iterator[tuple[Context, SingleThreadedExecutor, list[Any]]]:
    context = Context()
    rclpy.init(args=[], context=context)
    executor = SingleThreadedExecutor(context=context)
    nodes: list[Any] = []
    yield context, executor, nodes
    executor.shutdown()
    for node in reversed(nodes):
        node.destroy_node()
    rclpy.shutdown(context=context)


def _grid(values: list[int], origin: tuple[float, float]) -> OccupancyGrid:
    msg = OccupancyGrid()
    msg.info.width, msg.info.height, msg.info.resolution = len(values), 1, 0.0125
    msg.info.origin.position.x, msg.info.origin.position.y = origin
    msg.data = array.array('b', values)
    return msg


def test_the_threshold_is_the_planners_parameter_or_its_default() -> None:
    from ispace_planner.planner_node import PARAMS

    planner = place('planner', robot='ugv0')
    assert planner.value({'/ugv0/planner': {'occupied_threshold': 80}},
                         'occupied_threshold') == 80
    default = next(p.default for p in PARAMS if p.name == 'occupied_threshold')
    assert planner.value({'/ugv0/planner': {}}, 'occupied_threshold') == default


def test_edges_reachability_commands_and_frames_reach_the_state(ros: Any) -> None:
    context, executor, nodes = ros
    watcher = monitor_node('ugv0', context=context)
    nodes.append(watcher)
    state = RunState(goal=(1.0, 1.0), start=(0.2, 0.2), resolution=0.0125)
    Monitor(watcher, state, robot='ugv0', stamped=True, occupied_threshold=80)
    talker = rclpy.create_node('talker', context=context)
    nodes.append(talker)
    for node in nodes:
        executor.add_node(node)
    talker.create_publisher(OccupancyGrid, '/ugv0/edge_map', LATCHED_QOS).publish(
        _grid([0, 60, 80, 100], (0.5, -0.25)))
    talker.create_publisher(Bool, '/ugv0/goal_reachable', LATCHED_QOS).publish(
        Bool(data=False))
    talker.create_publisher(TwistStamped, '/ugv0/nc/cmd_vel', COMMAND_QOS).publish(
        TwistStamped())
    delivered = TwistStamped()
    delivered.twist.linear.x, delivered.twist.angular.z = 0.2, -0.5
    talker.create_publisher(TwistStamped, '/ugv0/cmd_vel', COMMAND_QOS).publish(delivered)
    # a frame that does not decode is counted, not kept
    talker.create_publisher(CompressedImage, '/camera/image_raw/compressed',
                            SENSOR_QOS).publish(CompressedImage(format='jpeg', data=b'xx'))
    assert spin_until(executor, lambda: (state.first_edges is not None
                                         and state.reachable is not None
                                         and state.commands == 1 and state.frames == 1
                                         and state.delivered != (0.0, 0.0)), timeout=10.0)
    assert state.first_edges is not None
    assert state.first_edges.tolist() == [[False, False, True, True]]
    assert state.origin == (0.5, -0.25)
    assert state.reachable is False and state.unreachable_since is not None
    assert state.delivered == (0.2, -0.5)
    assert state.last_frame is None
    assert state.first_command_t is not None
    assert np.array_equal(state.last_edges, state.first_edges)


def test_relay_drops_add_up_over_a_restart(ros: Any) -> None:
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    context, executor, nodes = ros
    watcher = monitor_node('ugv0', context=context)
    nodes.append(watcher)
    mon = Monitor(watcher, RunState(goal=(1.0, 1.0), start=(0.2, 0.2), resolution=0.0125),
                  robot='ugv0', stamped=True, occupied_threshold=50, diagnostics=True)
    pub = watcher.create_publisher(DiagnosticArray, '/diagnostics', 10)
    assert mon.dropped('/ugv0/uplink') is None

    def status(n_in: int, dropped: int) -> DiagnosticArray:
        values = [KeyValue(key='in', value=str(n_in)), KeyValue(key='dropped', value=str(dropped)),
                  KeyValue(key='delay_p50', value='')]
        return DiagnosticArray(status=[DiagnosticStatus(name='/ugv0/uplink', values=values)])

    executor.add_node(watcher)
    for n_in, dropped, total in ((50, 4, 4), (90, 7, 7), (10, 1, 8)):  # restarted at 10 in
        pub.publish(status(n_in, dropped))
        assert spin_until(executor, lambda t=total: mon.dropped('/ugv0/uplink') == t, 5.0), \
            mon.relays
