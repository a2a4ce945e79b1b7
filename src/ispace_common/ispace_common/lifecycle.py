"""Managed (lifecycle) nodes: the base of the planner, control and the relays.

A :class:`ManagedNode` builds everything at construction, as any node of the project (a bad
parameter fails fast there), so ``configure`` has nothing left to do; the lifecycle gates
what the node *does*: only an active node plans, commands or forwards. With the parameter
``autostart`` (the default) it configures and activates itself at once, so a node built
directly behaves as a plain node; with ``autostart: false`` it waits, unconfigured, for a
lifecycle manager (:mod:`ispace_common.lifecycle_manager`, or the run itself) to drive
``configure`` and ``activate`` through the standard ``~/change_state`` service.
"""

from __future__ import annotations

from typing import Any

from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn

from ispace_common.params import AUTOSTART

__all__ = ['AUTOSTART', 'ManagedNode']

UNCONFIGURED = 'unconfigured'
ACTIVE = 'active'
INACTIVE = 'inactive'


class ManagedNode(LifecycleNode):
    """A lifecycle node whose subclass hooks run when it becomes active or stops being so.

    :param lifecycle_services: offer the lifecycle services (a run that drives the
        transitions itself, in one process, builds its nodes without them).
    """

    def __init__(self, node_name: str, *, lifecycle_services: bool = True,
                 **kwargs: Any) -> None:
        # set on entering and leaving the active state, before the hooks run (the state
        # machine reads 'activating' or 'deactivating' while they do)
        self._active = False
        super().__init__(node_name, enable_communication_interface=lifecycle_services,
                         **kwargs)

    def start_lifecycle(self, autostart: bool) -> None:
        """End of construction: configure and activate now when ``autostart``."""
        if autostart:
            self.bring_up()

    def bring_up(self) -> None:
        """Configure (if unconfigured) and activate; what a manager does, done here."""
        if self.lifecycle_state == UNCONFIGURED:
            self.trigger_configure()
        if self.lifecycle_state == INACTIVE:
            self.trigger_activate()

    @property
    def lifecycle_state(self) -> str:
        """The state's label: ``unconfigured``, ``inactive``, ``active`` or ``finalized``."""
        label: str = self._state_machine.current_state[1]
        return label

    @property
    def active(self) -> bool:
        """Whether the node is active (plans, commands, forwards)."""
        return self._active

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Activate the managed entities, then the subclass's :meth:`activated`."""
        result: TransitionCallbackReturn = super().on_activate(state)
        self._active = True
        self.activated()
        return result

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """The subclass's :meth:`deactivated`, then the managed entities."""
        self._leave()
        result: TransitionCallbackReturn = super().on_deactivate(state)
        return result

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Shut down from any state: as a deactivation first if it was active."""
        self._leave()
        result: TransitionCallbackReturn = super().on_shutdown(state)
        return result

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        """An error in a transition: no longer active."""
        self._leave()
        result: TransitionCallbackReturn = super().on_error(state)
        return result

    def _leave(self) -> None:
        if self._active:
            self._active = False
            self.deactivated()

    def activated(self) -> None:
        """Called once the node is active."""

    def deactivated(self) -> None:
        """Called as the node stops being active."""
