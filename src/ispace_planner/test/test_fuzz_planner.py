"""Bad maps, goals and poses on the planner: refused, the last field kept, still solving."""

from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, given, settings
from ispace_common.conversions import array_to_occupancy_grid, make_pose_stamped
from ispace_common.fuzzing import FuzzStats
from ispace_common.qos import LATCHED_QOS
from ispace_common.testing import DiagnosticsProbe, fuzz_callback, spin_until
from ispace_planner.planner_node import PlannerNode
from sensor_msgs.msg import Image
from std_msgs.msg import Header

from ispace_common import strategies

H, W, RES = 30, 40, 0.1  # a small grid: a full solve is a fraction of a millisecond
N_BYTES, N_STRUCTURED = 2000, 500
SETTINGS = settings(max_examples=N_STRUCTURED, derandomize=True, deadline=None, database=None,
                    suppress_health_check=list(HealthCheck))


def _map(sec: int = 3, wall: int = 20):
    cells = np.zeros((H, W), np.int8)
    cells[5:25, wall] = 100  # a wall with gaps above and below
    header = Header(frame_id='map')
    header.stamp.sec = sec
    return array_to_occupancy_grid(cells, RES, header=header, stamp=header.stamp)


def _goal(x: float = 3.5, y: float = 1.5):
    return make_pose_stamped(x, y, 0.0, Header(frame_id='map'))


def test_every_input_byte_level_and_structured(ros) -> None:
    node = ros.add(PlannerNode(context=ros.context))
    node.on_map(_map())
    node.on_goal(_goal())
    assert node.field is not None
    cases = {'edge_map': (node.on_map, _map()), 'goal_pose': (node.on_goal, _goal()),
             'ugv_pose': (node.on_pose, _goal(0.5, 1.5))}
    for seed, (topic, (callback, base)) in enumerate(cases.items()):
        stats = fuzz_callback(callback, base, n=N_BYTES, seed=30 + seed)
        assert not stats.problems(min_called=N_BYTES // 2), (topic, stats.problems())
        assert node.guard.counts_of(topic) > 0, topic
    structured = FuzzStats()

    @SETTINGS
    @given(msg=strategies.occupancy_grids(width=W, height=H, resolution=RES))
    def maps(msg) -> None:
        structured.timed(node.on_map, msg)

    @SETTINGS
    @given(msg=strategies.pose_stamped(now=0.0, low=-1.0, high=5.0))
    def goals(msg) -> None:
        structured.timed(node.on_goal, msg)

    @SETTINGS
    @given(msg=strategies.pose_stamped(now=0.0, low=-1.0, high=5.0))
    def poses(msg) -> None:
        structured.timed(node.on_pose, msg)

    node.on_map(_map())
    for run in (maps, goals, poses):
        run()
        structured.sample_rss()
    assert not structured.problems(), structured.problems()
    reasons = node.guard.by_reason()
    for reason in ('non_finite', 'out_of_range', 'wrong_frame', 'bad_size', 'bad_resolution',
                   'goal_off_map', 'goal_occupied'):
        assert reasons[reason] > 0, (reason, reasons)

    fields: list[Image] = []
    ros.node('listener').create_subscription(Image, 'guidance_field', fields.append,
                                             LATCHED_QOS)
    solves = node.solves
    node.on_map(_map(sec=99, wall=15))  # a new map: not skipped as byte-identical
    node.on_goal(_goal(3.5, 2.5))
    assert node.solves > solves and node.field.goal == (24, 34)
    assert spin_until(ros.executor, lambda: any(f.header.stamp.sec == 99 for f in fields), 3.0)
    field = next(f for f in fields if f.header.stamp.sec == 99)
    assert (field.width, field.height, field.encoding) == (W, H, '32FC2')
    assert np.isfinite(np.frombuffer(field.data, np.float32)).all()
    probe = DiagnosticsProbe(ros.node('probe'))
    assert spin_until(ros.executor, lambda: probe.rejected('/planner') >= node.guard.total, 3.0)
