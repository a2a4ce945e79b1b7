"""Shared pytest fixtures: an isolated rclpy Context per test (see README, Testing)."""

from __future__ import annotations

import os
from collections.abc import Iterator

# A test's Context hears only itself: no discovery beyond its own DDS participant.
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'OFF'
os.environ.setdefault('RCUTILS_LOGGING_BUFFERED_STREAM', '1')

import pytest
from ispace_common.testing import RosHarness


@pytest.fixture
def ros() -> Iterator[RosHarness]:
    harness = RosHarness()
    try:
        yield harness
    finally:
        harness.close()
