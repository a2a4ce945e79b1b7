"""The project's pytest plugin (entry point ``pytest11``): isolation and the ``ros`` fixture.

Loaded by every pytest run of an environment where ``ispace_common`` is installed, from
``make test`` at the repository's root as from ``colcon test`` in one package's folder, so
each package's tests have the same fixtures and the same isolation. On import it keeps
every test's rclpy Context deaf to any other (``ROS_AUTOMATIC_DISCOVERY_RANGE=OFF``, before
rclpy is imported; a test that starts processes sets ``LOCALHOST`` and a private domain for
them) and buffers rcutils' log stream.

Tests marked ``host`` use what the whole machine shares (processes on DDS domains, ports,
network namespaces, the wall clock's pace); under pytest-xdist (``make test`` runs two
workers) they all go to one worker, one at a time, while the other takes the rest.
"""

from __future__ import annotations

import os
from collections.abc import Iterator

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'OFF'
os.environ.setdefault('RCUTILS_LOGGING_BUFFERED_STREAM', '1')

import pytest  # after the environment: rclpy reads it when imported

from ispace_common.testing import RosHarness

HOST_GROUP = 'host'


def pytest_configure(config: pytest.Config) -> None:
    """Register the ``host`` marker."""
    config.addinivalue_line(
        'markers', 'host: uses what the machine shares (processes, DDS domains, ports, '
        'namespaces, the wall clock): one at a time under pytest-xdist')


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Put every ``host`` test into one xdist group (``--dist loadgroup``), when xdist runs.

    First of the hooks: xdist's worker reads the groups in its own hook of this name.
    """
    if not config.pluginmanager.hasplugin('xdist'):
        return
    for item in items:
        if item.get_closest_marker('host') is not None:
            item.add_marker(pytest.mark.xdist_group(HOST_GROUP))


@pytest.fixture
def ros() -> Iterator[RosHarness]:
    """A private rclpy Context with an executor; its nodes destroyed before it shuts down."""
    harness = RosHarness()
    try:
        yield harness
    finally:
        harness.close()
