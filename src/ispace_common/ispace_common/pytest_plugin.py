"""The project's pytest plugin (entry point ``pytest11``): isolation and the ``ros`` fixture.

Loaded by every pytest run of an environment where ``ispace_common`` is installed, from
``make test`` at the repository's root as from ``colcon test`` in one package's folder, so
each package's tests have the same fixtures and the same isolation. On import it keeps
every test's rclpy Context deaf to any other (``ROS_AUTOMATIC_DISCOVERY_RANGE=OFF``, before
rclpy is imported; a test that starts processes sets ``LOCALHOST`` and a private domain for
them) and buffers rcutils' log stream.
"""

from __future__ import annotations

import os
from collections.abc import Iterator

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'OFF'
os.environ.setdefault('RCUTILS_LOGGING_BUFFERED_STREAM', '1')

import pytest  # after the environment: rclpy reads it when imported

from ispace_common.testing import RosHarness


@pytest.fixture
def ros() -> Iterator[RosHarness]:
    """A private rclpy Context with an executor; its nodes destroyed before it shuts down."""
    harness = RosHarness()
    try:
        yield harness
    finally:
        harness.close()
