"""The input guard counts per topic and reason, throttles its log, reports on diagnostics."""

from __future__ import annotations

import math
import time

import pytest
from ispace_common.fuzzing import byte_cases
from ispace_common.input_guard import LOG_INTERVAL, InputGuard
from ispace_common.testing import DiagnosticsProbe, spin_until
from ispace_common.validation import (
    InvalidInputError,
    check_grid_info,
    check_image_layout,
    check_point,
    unit_quaternion,
)


def test_counts_per_topic_and_reason_and_logs_once_a_second_per_reason(ros, capfd) -> None:
    node = ros.node('guarded')
    guard = InputGuard(node)
    start = time.monotonic()
    for _ in range(500):
        guard.reject('a', 'non_finite', 'x is NaN')
        guard.reject('b', 'non_finite', 'y is NaN')
        guard.reject('b', 'bad_size', 'too big')
    burst = time.monotonic() - start
    assert guard.counts[('a', 'non_finite')] == 500 and guard.counts[('b', 'bad_size')] == 500
    assert guard.counts_of('b') == 1000 and guard.total == 1500
    # one line per reason and started second at most
    assert guard.log_lines <= 2 * (1 + int(burst / LOG_INTERVAL))
    probe = DiagnosticsProbe(ros.node('probe'))
    assert spin_until(ros.executor, lambda: probe.rejected('/guarded') == 1500, 3.0)
    assert probe.rejected('/guarded', 'rejected/b/bad_size') == 500
    lines = [line for line in capfd.readouterr().err.splitlines() if 'refused' in line]
    assert 2 <= len(lines) <= guard.log_lines
    time.sleep(LOG_INTERVAL)  # a line again once the interval passed, with the count missed
    guard.reject('a', 'non_finite', 'x is NaN')
    assert guard.log_lines == len(lines) + 1


def test_validation_refuses_edge_values() -> None:
    for value in (math.nan, math.inf, 1e308):
        with pytest.raises(InvalidInputError):
            check_point('p', value, 0.0)
    check_point('p', -0.0, 1e6)
    assert unit_quaternion('q', 0.0, 0.0, 0.0, 1.005) == (0.0, 0.0, 0.0, 1.0)
    for q in ((0.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 2.0), (math.nan, 0.0, 0.0, 1.0)):
        with pytest.raises(InvalidInputError, match=r'quaternion|finite'):
            unit_quaternion('q', *q)
    with pytest.raises(InvalidInputError, match='step x height'):
        check_image_layout(height=2, width=3, step=3, data_len=5, channels=1, itemsize=1)
    for res in (0.0, -1.0, math.nan, math.inf):
        with pytest.raises(InvalidInputError, match='resolution'):
            check_grid_info(width=2, height=2, resolution=res, origin_x=0.0, origin_y=0.0)
    with pytest.raises(InvalidInputError, match='cells'):
        check_grid_info(width=2, height=2, resolution=0.1, origin_x=0.0, origin_y=0.0,
                        data_len=3)


def test_byte_cases_are_seeded_and_mostly_small_changes() -> None:
    base = bytes(range(256)) * 2
    one = list(byte_cases(base, 300, seed=1))
    assert one == list(byte_cases(base, 300, seed=1)) != list(byte_cases(base, 300, seed=2))
    kinds = {kind for kind, _ in one}
    assert kinds == {'flip', 'length', 'truncate', 'extend', 'random'}
    flips = [raw for kind, raw in one if kind == 'flip']
    assert len(flips) > 150
    for raw in flips:
        bits = sum(bin(a ^ b).count('1') for a, b in zip(raw, base, strict=True))
        assert 1 <= bits <= 4


def test_every_node_reports_on_the_one_diagnostics_topic_naming_its_robot(ros) -> None:
    from diagnostic_msgs.msg import DiagnosticArray

    heard: list[DiagnosticArray] = []
    ros.node('aggregator').create_subscription(DiagnosticArray, '/diagnostics', heard.append,
                                               10)
    InputGuard(ros.node('planner', namespace='ugv3'))  # an NC node
    InputGuard(ros.node('sim'))  # a site node
    ids = {}
    assert spin_until(ros.executor, lambda: len(ids.update(
        {s.name: s.hardware_id for m in heard for s in m.status}) or ids) >= 2, 5.0)
    assert ids == {'/ugv3/planner': 'ugv3', '/sim': 'site'}


def test_the_frame_names() -> None:
    from ispace_common.frames import base_link, robot_of

    assert base_link('ugv0') == 'ugv0/base_link' and base_link('') == 'base_link'
    assert robot_of('/ugv3') == 'ugv3' and robot_of('/') == '' and robot_of('/a/b/') == 'b'
