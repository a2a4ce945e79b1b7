"""The in-process runner's executor: deterministic order, a kept wait set, callback timing."""

from __future__ import annotations

import time
from array import array
from collections import defaultdict
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

from rclpy.duration import Duration
from rclpy.event_handler import EventHandler
from rclpy.exceptions import InvalidHandle
from rclpy.executors import (
    ConditionReachedException,
    ExternalShutdownException,
    ShutdownException,
    SingleThreadedExecutor,
    TimeoutException,
    TimeoutObject,
)
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.qos import ReliabilityPolicy
from rclpy.timer import Timer
from rclpy.utilities import timeout_sec_to_nsec
from rclpy.waitable import NumberOfEntities

# what one wait yields: the handler (a task), its entity, its node (None for a task's own)
Ready = tuple[Any, Any, Node | None]


@dataclass
class _NodeEntities:
    """One node's entities that a wait may hold, in the order rclpy visits them."""

    node: Node
    timers: list[Any]
    subscriptions: list[Any]
    guards: list[Any]
    clients: list[Any]
    services: list[Any]
    waitables: list[Any]


@dataclass
class _WaitPlan:
    """The entities of an executor's nodes as last seen, and a wait set that holds them all.

    :param key: each node with its entity lists (changes when one is created or destroyed).
    :param kinds: per kind (subscriptions, clients, services, timers), every node's entities
        with their handles, in node order.
    """

    key: tuple[Any, ...]
    nodes: list[_NodeEntities]
    kinds: tuple[list[tuple[Any, Any]], ...]
    wait_set: Any = None
    # the wait set's room: subscriptions, guards, timers, clients, services, events
    capacity: tuple[int, ...] = (0, 0, 0, 0, 0, 0)


class OrderedExecutor(SingleThreadedExecutor):
    """A single-threaded executor that visits its nodes in the order they were added.

    rclpy keeps an executor's nodes in a set, whose order follows the nodes' addresses and
    so changes from process to process: which of two ready callbacks runs first (the
    planner's or the controller's, say) would then differ between two runs of one seed.

    :param quiet_events: do not wait on the QoS event handlers of publishers and
        subscriptions (they only log an incompatible QoS or type): every wait visits each
        such waitable in Python, and a run's 30 of them took half of each wait. For one
        process whose QoS are all its own.
    """

    def __init__(self, *, quiet_events: bool = False, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self._ordered: list[Node] = []
        self._quiet_events = quiet_events
        self._plan: _WaitPlan | None = None  # kept between waits

    def can_execute(self, entity: Any) -> bool:
        """Whether ``entity`` is waited on and run now (never a QoS event when quiet)."""
        if self._quiet_events and isinstance(entity, EventHandler):
            return False
        return bool(super().can_execute(entity))

    def add_node(self, node: Node) -> bool:
        """Add ``node`` after the nodes added before it."""
        added = super().add_node(node)
        if node not in self._ordered:
            self._ordered.append(node)
        return added

    def remove_node(self, node: Node) -> None:
        """Remove ``node``; the others keep their order."""
        super().remove_node(node)
        if node in self._ordered:
            self._ordered.remove(node)

    def get_nodes(self) -> list[Node]:
        """The executor's nodes in the order they were added."""
        present = set(super().get_nodes())
        return [n for n in self._ordered if n in present]

    def shutdown(self, timeout_sec: float | None = None) -> bool:
        """Shut down as rclpy's executor does, releasing the kept wait set."""
        self._plan = None
        return bool(super().shutdown(timeout_sec))

    def _entities_of(self, nodes: list[Node]) -> _WaitPlan:
        """The wait plan of ``nodes``: the kept one while no entity was created or destroyed."""
        # rclpy 7.1's own lists (its properties are generators: hundreds of QoS event
        # handlers a wait); the kept-wait test fails if they are renamed
        key = tuple((n, tuple(n._subscriptions), tuple(n._timers), tuple(n._clients),
                     tuple(n._services), tuple(n._guards), tuple(n._Node__waitables))
                    for n in nodes)
        plan = self._plan
        if plan is not None and plan.key == key:
            return plan
        keep = self._waits_on
        per_node = [_NodeEntities(n, [e for e in timers if keep(e)], [e for e in subs if keep(e)],
                                  [e for e in guards if keep(e)], [e for e in clients if keep(e)],
                                  [e for e in services if keep(e)], [e for e in waits if keep(e)])
                    for n, subs, timers, clients, services, guards, waits in key]
        kinds = tuple([(e, e.handle) for ne in per_node for e in getattr(ne, kind)]
                      for kind in ('subscriptions', 'clients', 'services', 'timers'))
        self._plan = _WaitPlan(key=key, nodes=per_node, kinds=kinds)
        return self._plan

    def _waits_on(self, entity: Any) -> bool:
        """Whether ``entity`` is ever waited on (never a QoS event when quiet)."""
        return not (self._quiet_events and isinstance(entity, EventHandler))

    def _wait_for_ready_callbacks(self, timeout_sec: float | TimeoutObject | None = None,
                                  nodes: list[Node] | None = None,
                                  condition: Callable[[], bool] = lambda: False,
                                  ) -> Iterator[Ready]:
        """Wait for ready callbacks as rclpy does: the same work, in the same order.

        rclpy gathers every node's entities, enters each handle through an ``ExitStack`` and
        builds a new wait set on every wait; a lockstep run waits twice a step. Here the
        entity lists and one wait set are kept while no entity is created or destroyed; what
        is waited on (what can run now) is still chosen afresh on each wait.
        """
        timeout_nsec = timeout_sec_to_nsec(
            timeout_sec.timeout if isinstance(timeout_sec, TimeoutObject) else timeout_sec)
        timeout_timer = (Timer(None, None, timeout_nsec, self._clock, context=self._context)
                         if timeout_nsec > 0 else None)
        yielded = False
        while not yielded and not self._is_shutdown and not condition():
            use = self.get_nodes() if nodes is None else nodes
            with self._tasks_lock:
                tasks = list(self._tasks)
            if tasks:
                for task, entity, node in reversed(tasks):
                    if (not task.executing() and not task.done()
                            and (node is None or node in use)):
                        yielded = True
                        yield task, entity, node
                with self._tasks_lock:
                    self._tasks = [t for t in self._tasks
                                   if not t[0].done() and not t[0].cancelled()]
            ready: dict[str, set[int]] = {}
            for work in self._wait_once(self._entities_of(use), timeout_nsec, timeout_timer,
                                        ready):
                yielded = True
                yield work
            if timeout_nsec == 0 or (timeout_timer is not None
                                     and timeout_timer.handle.pointer in ready['timer']):
                raise TimeoutException()
        if self._is_shutdown:
            raise ShutdownException()
        if condition():
            raise ConditionReachedException()

    def _wait_once(self, plan: _WaitPlan, timeout_nsec: int, timeout_timer: Timer | None,
                   ready: dict[str, set[int]]) -> Iterator[Ready]:
        """One wait on what ``plan`` holds that can run now; the ready work in rclpy's order.

        :param ready: filled with the ready entities' pointers by kind.
        """
        chosen = [[(e, h) for e, h in pairs
                   if not e._executor_event and e.callback_group.can_execute(e)]
                  for pairs in plan.kinds]
        if timeout_timer is not None:
            chosen[3].append((timeout_timer, timeout_timer.handle))
        guards = []
        for ne in plan.nodes:
            for gc in ne.guards:
                if not gc._executor_event and gc.callback_group.can_execute(gc):
                    if gc._executor_triggered:  # triggered but not handled: again
                        gc.trigger()
                    guards.append((gc, gc.handle))
        guards += [(self._guard, self._guard.handle), (self._sigint_gc, self._sigint_gc.handle)]
        waitables = [w for ne in plan.nodes for w in ne.waitables
                     if not w._executor_event and w.callback_group.can_execute(w)]
        entered: list[Any] = []

        def enter(pairs: list[tuple[Any, Any]]) -> list[tuple[Any, Any]]:
            kept = []
            for pair in pairs:
                try:
                    pair[1].__enter__()
                except InvalidHandle:
                    continue
                entered.append(pair[1])
                kept.append(pair)
            return kept

        try:
            subs, clients, services, timers = (enter(pairs) for pairs in chosen)
            guards = enter(guards)
            kept = [w for w, _ in enter([(w, w) for w in waitables])]
            count = NumberOfEntities(len(subs), len(guards), len(timers), len(clients),
                                     len(services))
            for w in kept:
                count += w.get_num_entities()
            need = (count.num_subscriptions, count.num_guard_conditions, count.num_timers,
                    count.num_clients, count.num_services, count.num_events)
            self._context.handle.__enter__()
            entered.append(self._context.handle)
            if plan.wait_set is None or any(n > c for n, c in zip(need, plan.capacity,
                                                                  strict=True)):
                # room for what this wait holds and for whatever an earlier one held
                plan.capacity = tuple(map(max, need, plan.capacity))
                plan.wait_set = _rclpy.WaitSet(*plan.capacity, self._context.handle)
            wait_set = plan.wait_set
            wait_set.clear_entities()
            for _, h in subs:
                wait_set.add_subscription(h)
            for _, h in clients:
                wait_set.add_client(h)
            for _, h in services:
                wait_set.add_service(h)
            for _, h in timers:
                wait_set.add_timer(h)
            for _, h in guards:
                wait_set.add_guard_condition(h)
            for w in kept:
                w.add_to_wait_set(wait_set)
            wait_set.wait(timeout_nsec)
            if self._is_shutdown:
                raise ShutdownException()
            if not self._context.ok():
                raise ExternalShutdownException()
            for kind in ('subscription', 'guard_condition', 'timer', 'client', 'service'):
                ready[kind] = set(wait_set.get_ready_entities(kind))
            for gc, h in guards:  # guards are taken by the wait: mark them before yielding
                if h.pointer in ready['guard_condition']:
                    gc._executor_triggered = True
            waited = set(map(id, kept))
            for ne in plan.nodes:
                for wt in ne.waitables:
                    if (id(wt) in waited and wt.is_ready(wait_set)
                            and wt.callback_group.can_execute(wt)):
                        yield self._make_handler(wt, ne.node, self._take_waitable), wt, ne.node
        finally:
            for h in reversed(entered):
                h.__exit__(None, None, None)
        subs_ready, timers_ready = ready['subscription'], ready['timer']
        clients_ready, services_ready = ready['client'], ready['service']
        for ne in plan.nodes:
            node = ne.node
            for tmr in ne.timers:
                if (tmr.handle.pointer in timers_ready and tmr.handle.is_timer_ready()
                        and tmr.callback_group.can_execute(tmr)):
                    yield self._make_handler(tmr, node, self._take_timer), tmr, node
            for sub in ne.subscriptions:
                if sub.handle.pointer in subs_ready and sub.callback_group.can_execute(sub):
                    yield self._make_handler(sub, node, self._take_subscription), sub, node
            for gc in ne.guards:
                if gc._executor_triggered and gc.callback_group.can_execute(gc):
                    yield self._make_handler(gc, node, self._take_guard_condition), gc, node
            for cli in ne.clients:
                if cli.handle.pointer in clients_ready and cli.callback_group.can_execute(cli):
                    yield self._make_handler(cli, node, self._take_client), cli, node
            for srv in ne.services:
                if srv.handle.pointer in services_ready and srv.callback_group.can_execute(srv):
                    yield self._make_handler(srv, node, self._take_service), srv, node


def deliver_latched(nodes: list[Node], timeout: float) -> list[str]:
    """Wait until every reliable publisher of ``nodes`` is acknowledged by all its readers.

    A reader that joins after a latched (transient local) sample was published gets it from
    a DDS thread, not inside ``publish``: a wait right after may or may not see it (the
    camera's world, the first collision count), so on a busy machine a lockstep run would
    start a few steps later than on an idle one. Called once every node exists, before the
    first step; what is published from then on reaches readers already matched, at once.

    :param timeout: [s] for each publisher.
    :returns: the topics still unacknowledged after ``timeout`` (empty: all delivered).
    """
    late = []
    for node in nodes:
        for pub in node.publishers:
            if (pub.qos_profile.reliability == ReliabilityPolicy.RELIABLE
                    and not pub.wait_for_all_acked(Duration(seconds=timeout))):
                late.append(pub.topic_name)
    return late


class CallbackTimer:
    """Runs ready callbacks of an executor one at a time, timing each by its node.

    :param background: an executor whose callbacks run only when ``executor`` has none
        ready (the planner's solve, off the command's path: a frame's command is not held
        up by it in one process either); None: ``executor`` alone.
    """

    def __init__(self, executor: SingleThreadedExecutor, *,
                 background: SingleThreadedExecutor | None = None) -> None:
        self.executor = executor
        self.background = background
        self.background_seconds = 0.0  # wall time in background callbacks (reset by its user)
        # (fully qualified node name, last part of the topic name or 'timer') -> durations [s],
        # flat arrays of doubles: a long run calls hundreds of callbacks a second
        self.times: dict[tuple[str, str], array[float]] = defaultdict(lambda: array('d'))
        self.last_end = time.monotonic()  # when the newest callback returned

    def run_one(self, timeout: float) -> bool:
        """Run one ready callback (waiting up to ``timeout`` [s]); whether one ran.

        The foreground executor's first; the background's when it has none ready.
        """
        if self.background is None:
            return self._run(self.executor, timeout)
        # a look for ready callbacks ends when its batch is run: the second one is fresh, so
        # a message the batch published is taken before the background's turn
        return (self._run(self.executor, 0.0) or self._run(self.executor, 0.0)
                or self._run(self.background, 0.0) or self._run(self.executor, timeout))

    def _run(self, executor: SingleThreadedExecutor, timeout: float) -> bool:
        """Run one ready callback of ``executor``; whether one ran."""
        try:
            handler, entity, node = executor.wait_for_ready_callbacks(timeout_sec=timeout)
        except TimeoutException:
            return False
        t0 = time.perf_counter()
        handler()
        topic = getattr(entity, 'topic_name', None) or 'timer'
        # a task (a coroutine or a future's done callback) belongs to no node
        owner = node.get_fully_qualified_name() if node is not None else '(task)'
        key = (owner, topic.rsplit('/', 1)[-1])
        took = time.perf_counter() - t0
        self.times[key].append(took)
        if executor is self.background:
            self.background_seconds += took
        self.last_end = time.monotonic()
        if handler.exception() is not None:
            raise handler.exception()
        return True

    def drain(self) -> None:
        """Run the callbacks ready now: the foreground's, then the background's.

        One look for ready callbacks each, so a message published by one of them is taken
        at the next drain (lockstep: one hop per tick).
        """
        while self._run(self.executor, 0.0):
            pass
        while self.background is not None and self._run(self.background, 0.0):
            pass
