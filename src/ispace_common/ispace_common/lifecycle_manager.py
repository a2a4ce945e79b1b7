"""The lifecycle manager node: brings its managed nodes up, and again after a restart.

Like Nav2's ``lifecycle_manager`` with ``autostart``: every ``check_period`` it asks each
node of ``node_names`` its state (``~/get_state``) and drives ``configure`` then
``activate`` (``~/change_state``) on one that is not active, so a node started again by
its supervisor (unconfigured, ``autostart: false``) is active again within a period. A
node that does not answer is asked again next period. The states it last heard are on
``/diagnostics``.
"""

from __future__ import annotations

import sys
from typing import Any

from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetState
from rclpy.client import Client
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.task import Future

from ispace_common.input_guard import InputGuard
from ispace_common.lifecycle import ACTIVE, INACTIVE, UNCONFIGURED
from ispace_common.node_main import run_node
from ispace_common.params import Param, declare_params

PARAMS = (
    Param('node_names', '', "The managed nodes, comma-separated, relative to this node's "
          'namespace (or absolute)', read_only=True),
    Param('check_period', 0.5, 'Between two looks at every node [s of steady time]',
          low=0.05, high=60.0, read_only=True),
)

_TRANSITIONS = {UNCONFIGURED: Transition.TRANSITION_CONFIGURE,
                INACTIVE: Transition.TRANSITION_ACTIVATE}


class _Managed:
    """What the manager knows of one node: its clients, its last state, a call in flight."""

    def __init__(self, node: Node, name: str) -> None:
        self.name = name
        self.get: Client = node.create_client(GetState, f'{name}/get_state')
        self.change: Client = node.create_client(ChangeState, f'{name}/change_state')
        self.state = 'unknown'
        self.pending: Future | None = None
        self.activations = 0


class LifecycleManagerNode(Node):
    """Keeps every node of ``node_names`` active."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('lifecycle_manager', **kwargs)
        values = declare_params(self, PARAMS)
        names = [n.strip() for n in values['node_names'].split(',') if n.strip()]
        self.managed = {n: _Managed(self, n) for n in names}
        self.guard = InputGuard(self, extra=self.states)
        self.create_timer(values['check_period'], self.check,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))

    def states(self) -> dict[str, object]:
        """Each node's last state and the activations driven (the diagnostics' values)."""
        out: dict[str, object] = {}
        for name, m in self.managed.items():
            out[f'{name}.state'] = m.state
            out[f'{name}.activations'] = m.activations
        return out

    @property
    def all_active(self) -> bool:
        """Whether every managed node last said it is active."""
        return all(m.state == ACTIVE for m in self.managed.values())

    def check(self) -> None:
        """Ask every node without a call in flight its state."""
        for m in self.managed.values():
            if m.pending is None and m.get.service_is_ready():
                m.pending = m.get.call_async(GetState.Request())
                m.pending.add_done_callback(lambda f, m=m: self._on_state(m, f))

    def _on_state(self, m: _Managed, future: Future) -> None:
        m.pending = None
        result = future.result()
        if result is None:
            return
        m.state = str(result.current_state.label)
        transition = _TRANSITIONS.get(m.state)
        if transition is not None and m.change.service_is_ready():
            request = ChangeState.Request()
            request.transition.id = transition
            m.pending = m.change.call_async(request)
            m.pending.add_done_callback(lambda f, m=m, t=transition: self._on_change(m, t, f))

    def _on_change(self, m: _Managed, transition: int, future: Future) -> None:
        m.pending = None
        result = future.result()
        if result is None or not result.success:
            self.get_logger().warning(f'{m.name}: transition {transition} failed',
                                      throttle_duration_sec=5.0)
            return
        if transition == Transition.TRANSITION_ACTIVATE:
            m.state = ACTIVE
            m.activations += 1
            self.get_logger().info(f'{m.name} is active')
        else:
            m.state = INACTIVE
            self.check()  # on to activate at once


def main(args: list[str] | None = None) -> None:
    """Console script ``ispace-lifecycle-manager``."""
    sys.exit(run_node(lambda: LifecycleManagerNode(), args))
