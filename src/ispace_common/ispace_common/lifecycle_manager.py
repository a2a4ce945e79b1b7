"""The lifecycle manager node: brings its managed nodes up, and again after a restart.

Like Nav2's ``lifecycle_manager`` with ``autostart``: every ``check_period`` it asks each
node of ``node_names`` its state (``~/get_state``) and drives ``configure`` then
``activate`` (``~/change_state``) on one that is not active, so a node started again by
its supervisor (unconfigured, ``autostart: false``) is active again within a period. A
call that has no answer after ``call_timeout`` (the node died while it was asked) is dropped
and the node asked again. The states it last heard are on ``/diagnostics``.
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
    Param('call_timeout', 2.0, 'A service call unanswered this long is dropped and made '
          'again [s of steady time]', low=0.1, high=600.0, read_only=True),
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
        self.client: Client | None = None  # the client of the call in flight
        self.since = 0.0  # [s of steady time] the call in flight was made
        self.activations = 0
        self.timeouts = 0

    def call(self, client: Client, request: Any, now: float) -> Future:
        """Make a call (the one in flight)."""
        self.pending, self.client, self.since = client.call_async(request), client, now
        return self.pending

    def drop_call(self) -> None:
        """Forget the call in flight (its node died, or it was answered)."""
        if self.pending is not None and self.client is not None and not self.pending.done():
            self.client.remove_pending_request(self.pending)
        self.pending = self.client = None


class LifecycleManagerNode(Node):
    """Keeps every node of ``node_names`` active."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('lifecycle_manager', **kwargs)
        values = declare_params(self, PARAMS)
        names = [n.strip() for n in values['node_names'].split(',') if n.strip()]
        self.managed = {n: _Managed(self, n) for n in names}
        self.call_timeout = float(values['call_timeout'])
        self.guard = InputGuard(self, extra=self.states)
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(values['check_period'], self.check, clock=self._steady)

    def _now(self) -> float:
        return float(self._steady.now().nanoseconds * 1e-9)

    def states(self) -> dict[str, object]:
        """Each node's last state and the activations driven (the diagnostics' values)."""
        out: dict[str, object] = {}
        for name, m in self.managed.items():
            out[f'{name}.state'] = m.state
            out[f'{name}.activations'] = m.activations
            out[f'{name}.timeouts'] = m.timeouts
        return out

    @property
    def all_active(self) -> bool:
        """Whether every managed node last said it is active."""
        return all(m.state == ACTIVE for m in self.managed.values())

    def check(self) -> None:
        """Ask every node without a call in flight its state; drop a call gone unanswered."""
        now = self._now()
        for m in self.managed.values():
            if m.pending is not None and now - m.since > self.call_timeout:
                m.drop_call()
                m.timeouts += 1
                m.state = 'unknown'
            if m.pending is None and m.get.service_is_ready():
                future = m.call(m.get, GetState.Request(), now)
                future.add_done_callback(lambda f, m=m: self._on_state(m, f))

    def _on_state(self, m: _Managed, future: Future) -> None:
        if future is not m.pending:
            return  # a call that was dropped
        m.pending = m.client = None
        result = future.result()
        if result is None:
            return
        m.state = str(result.current_state.label)
        transition = _TRANSITIONS.get(m.state)
        if transition is not None and m.change.service_is_ready():
            request = ChangeState.Request()
            request.transition.id = transition
            change = m.call(m.change, request, self._now())
            change.add_done_callback(lambda f, m=m, t=transition: self._on_change(m, t, f))

    def _on_change(self, m: _Managed, transition: int, future: Future) -> None:
        if future is not m.pending:
            return  # a call that was dropped
        m.pending = m.client = None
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
