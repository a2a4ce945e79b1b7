"""Managed nodes and the lifecycle manager, in-process with real rclpy services."""

from __future__ import annotations

from typing import Any

from ispace_common.lifecycle import ManagedNode
from ispace_common.lifecycle_manager import LifecycleManagerNode
from ispace_common.params import AUTOSTART, declare_params
from ispace_common.testing import spin_until
from rclpy.parameter import Parameter


class _Worker(ManagedNode):
    """Counts its activations and deactivations."""

    def __init__(self, name: str, **kwargs: Any) -> None:
        super().__init__(name, **kwargs)
        self.events: list[str] = []
        values = declare_params(self, (AUTOSTART,))
        self.start_lifecycle(values['autostart'])

    def activated(self) -> None:
        self.events.append('activated')

    def deactivated(self) -> None:
        self.events.append('deactivated')


def _worker(ros, name: str, autostart: bool) -> _Worker:
    node = _Worker(name, context=ros.context,
                   parameter_overrides=[Parameter('autostart', value=autostart)])
    ros.add(node)
    return node


def test_built_directly_a_managed_node_is_active_and_told_not_to_it_waits(ros) -> None:
    plain = _worker(ros, 'plain', True)
    waiting = _worker(ros, 'waiting', False)
    assert plain.active and plain.events == ['activated']
    assert waiting.lifecycle_state == 'unconfigured' and not waiting.active
    assert waiting.events == []
    waiting.bring_up()
    assert waiting.active and waiting.events == ['activated']
    waiting.trigger_deactivate()
    assert waiting.lifecycle_state == 'inactive' and waiting.events[-1] == 'deactivated'


def test_the_manager_activates_its_nodes_and_a_restarted_one_again(ros) -> None:
    first = _worker(ros, 'a', False)
    other = _worker(ros, 'b', False)
    manager = ros.add(LifecycleManagerNode(context=ros.context, parameter_overrides=[
        Parameter('node_names', value='a, b'), Parameter('check_period', value=0.05)]))
    assert spin_until(ros.executor, lambda: first.active and other.active, 20.0)
    assert spin_until(ros.executor, lambda: manager.all_active, 5.0)
    # the node dies and its supervisor starts it again: unconfigured, under the same name
    ros.executor.remove_node(first)
    ros.nodes.remove(first)
    first.destroy_node()
    again = _worker(ros, 'a', False)
    assert spin_until(ros.executor, lambda: manager.managed['a'].activations == 2, 20.0)
    assert again.active and manager.managed['b'].activations == 1
    assert manager.states()['a.state'] == 'active'


def test_a_call_the_node_never_answers_is_dropped_and_made_again(ros) -> None:
    from lifecycle_msgs.srv import GetState
    from rclpy.node import Node

    # a node that offers get_state but never answers (no executor spins it): one that died
    # while it was asked
    ghost = Node('ghost', context=ros.context)
    ghost.create_service(GetState, 'ghost/get_state', lambda req, res: res)
    manager = ros.add(LifecycleManagerNode(context=ros.context, parameter_overrides=[
        Parameter('node_names', value='ghost'), Parameter('check_period', value=0.05),
        Parameter('call_timeout', value=0.3)]))
    assert spin_until(ros.executor, lambda: manager.managed['ghost'].timeouts >= 1, 20.0)
    ghost.destroy_node()
    again = _worker(ros, 'ghost', False)  # started again: answers now
    assert spin_until(ros.executor, lambda: manager.managed['ghost'].activations == 1, 20.0)
    assert again.active
