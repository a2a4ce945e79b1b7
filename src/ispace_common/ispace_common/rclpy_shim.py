"""The few private rclpy interfaces the project uses, in one place.

rclpy 7.1 (Jazzy) has no public API for these; each function names what it reaches into,
and ``test/test_rclpy_shim.py`` fails as soon as an rclpy release moves it.

- :func:`make_wait_set`: the C-level wait set that ``rclpy.wait_for_message`` itself uses,
  so a thread can wait on one subscription and one guard condition without an executor.
- :func:`share_time_source`: lets many nodes of one process follow a single ``/clock``
  subscription (the lockstep runner), instead of one per node.

:class:`ispace_common.executors.OrderedExecutor` overrides rclpy's executor wait itself (its
own module, since it is a whole method); ``test/test_executors.py`` checks it against
rclpy's.
"""

from __future__ import annotations

from typing import Any

from rclpy.clock import Clock
from rclpy.context import Context
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node


def make_wait_set(context: Context, *, subscriptions: int, guard_conditions: int) -> Any:
    """A bare rcl wait set with room for that many subscriptions and guard conditions.

    Use it as ``rclpy.wait_for_message`` does: ``clear_entities``, ``add_subscription(
    sub.handle)``, ``add_guard_condition(gc.handle)``, ``wait(timeout_ns)``,
    ``get_ready_entities('subscription')``, each under the entity's handle lock.
    """
    return _rclpy.WaitSet(subscriptions, guard_conditions, 0, 0, 0, 0, context.handle)


def share_time_source(owner: Node, clock: Clock) -> None:
    """Make ``clock`` follow ``owner``'s time source (its ``use_sim_time`` and ``/clock``).

    The clock's own node keeps ``use_sim_time`` off; its time is sim time all the same.
    """
    owner._time_source.attach_clock(clock)
