"""The relay's two ends: where its input is taken and its output published.

:class:`Transport` puts the raw input subscription and the output publisher on the relay's
node, on a helper node of its own domain (the input thread's), or on a helper node of a
second rclpy ``Context`` on another ROS domain (:class:`DomainSide`). Both ends mirror the
reliability and durability the input's publishers offer (``ispace_common.qos``).

With ``threaded`` the input is taken by an :class:`InputThread`, which waits on a bare wait
set holding that one subscription and one guard condition, so a message costs one wait-set
wake-up and no executor pass over the node's other entities. Otherwise the subscription's
callback takes it in whichever executor spins the input node. Either way a wake-up takes
the whole backlog (up to :data:`MAX_BATCH` messages) and hands it to ``on_batch``.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Any

import rclpy
from ispace_common.qos import keep_last
from ispace_common.rclpy_shim import make_wait_set
from rclpy.context import Context
from rclpy.exceptions import InvalidHandle
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.guard_condition import GuardCondition
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.subscription import Subscription

MAX_BATCH = 100  # messages taken per wake-up at most
INPUT_WAIT_NS = 100_000_000  # the input thread looks at its stop flag at least this often
_IN_DEPTH = 50  # input history: absorbs executor hiccups at kHz rates
_OUT_DEPTH = 10  # output history (1 when transient local: the latched pattern)

Batch = list[bytes]


class DomainSide:
    """A Context on another ROS domain with a helper node (spun in a thread if ``spin``)."""

    def __init__(self, domain_id: int, *, name: str, namespace: str, spin: bool) -> None:
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = Node(name, context=self.context, namespace=namespace,
                         start_parameter_services=False, enable_rosout=False)
        self._executor: SingleThreadedExecutor | None = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        if spin:
            self._executor = SingleThreadedExecutor(context=self.context)
            self._executor.add_node(self.node)
            self._thread = threading.Thread(target=self._spin, name=name, daemon=True)
            self._thread.start()

    def _spin(self) -> None:
        assert self._executor is not None
        try:
            while not self._stop.is_set() and self.context.ok():
                self._executor.spin_once(timeout_sec=0.05)
        except ExternalShutdownException:
            pass

    def close(self) -> None:
        """Stop the spin thread, destroy the node and shut the Context down."""
        self._stop.set()
        if self._thread is not None and self._executor is not None:
            self._thread.join(timeout=2.0)
            self._executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def take_batch(sub: Subscription, batch: Batch) -> None:
    """Append what waits on ``sub`` to ``batch``, up to :data:`MAX_BATCH` in all."""
    with sub.handle:
        while len(batch) < MAX_BATCH:
            taken = sub.handle.take_message(sub.msg_type, True)
            if taken is None:
                break
            batch.append(taken[0])


class InputThread:
    """A thread that waits on one subscription and its own guard condition, nothing else.

    :param node: the (unspun) node the subscription belongs to; the guard condition is
        created on it.
    :param on_batch: called with the messages taken at one wake-up.
    :param on_idle: called when a wait ended without a message (timeout or wake).
    :param wait_ns: how long the next wait may last [ns].
    """

    def __init__(self, node: Node, *, name: str, on_batch: Callable[[Batch], None],
                 on_idle: Callable[[], None], wait_ns: Callable[[], int]) -> None:
        self._node = node
        self._on_batch = on_batch
        self._on_idle = on_idle
        self._wait_ns = wait_ns
        self._wake: GuardCondition = node.create_guard_condition(lambda: None)
        self._stop = threading.Event()
        self._sub: Subscription | None = None
        self._thread: threading.Thread | None = threading.Thread(
            target=self._loop, name=name, daemon=True)

    def start(self) -> None:
        """Start waiting."""
        assert self._thread is not None
        self._thread.start()

    def watch(self, sub: Subscription) -> None:
        """Wait on ``sub`` from now on (a new subscription after a QoS change)."""
        self._sub = sub
        self._wake.trigger()

    def stop(self) -> None:
        """Ask the thread to end and join it."""
        if self._thread is None:
            return
        self._stop.set()
        self._wake.trigger()
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)
        self._thread = None

    def _loop(self) -> None:
        context = self._node.context
        wait_set = make_wait_set(context, subscriptions=1, guard_conditions=1)
        while not self._stop.is_set() and context.ok():
            sub = self._sub
            batch: Batch = []
            try:
                with self._wake.handle:
                    wait_set.clear_entities()
                    wait_set.add_guard_condition(self._wake.handle)
                    if sub is None:
                        wait_set.wait(INPUT_WAIT_NS)
                        continue
                    with sub.handle:
                        wait_set.add_subscription(sub.handle)
                        wait_set.wait(self._wait_ns())
                        if sub.handle.pointer in wait_set.get_ready_entities('subscription'):
                            take_batch(sub, batch)
            except InvalidHandle:  # replaced (QoS change) or shutting down: look again
                continue
            except Exception:  # the context went away under the wait
                if self._stop.is_set() or not context.ok():
                    return
                raise
            if batch:
                self._on_batch(batch)
            else:
                self._on_idle()


class Transport:
    """The input subscription and the output publisher of a relay, wherever they live.

    :param node: the relay's node; an end on its own domain lives on it, unless the input
        is threaded (then a helper ``<name>_input`` node that no executor spins holds it).
    :param in_domain: ROS domain of the input (another one than the node's: a
        :class:`DomainSide`, spun in a thread of its own unless ``threaded``).
    :param out_domain: ROS domain of the output.
    :param threaded: take the input on an :class:`InputThread`.
    :param lock: held while the publisher is replaced (the releases publish under it).
    :param on_batch: called with the messages taken at one wake-up, on whichever thread.
    :param on_idle: (``threaded``) called when the input thread woke without a message.
    :param wait_ns: (``threaded``) how long the input thread may wait [ns].
    """

    def __init__(self, node: Node, *, name: str, in_domain: int, out_domain: int,
                 threaded: bool, lock: threading.Lock, on_batch: Callable[[Batch], None],
                 on_idle: Callable[[], None], wait_ns: Callable[[], int]) -> None:
        own = node.context.get_domain_id()
        namespace = node.get_namespace()
        self._sides: list[DomainSide] = []
        self._lock = lock
        self._on_batch = on_batch
        self.in_node: Node = node
        self.out_node: Node = node
        self._own_input_node = False
        if in_domain != own:
            side = DomainSide(in_domain, name=f'{name}_input', namespace=namespace,
                              spin=not threaded)
            self._sides.append(side)
            self.in_node = side.node
        elif threaded:
            # a node of its own that no executor spins: the input thread takes its messages
            self.in_node = Node(f'{name}_input', context=node.context, namespace=namespace,
                                start_parameter_services=False, enable_rosout=False)
            self._own_input_node = True
        if out_domain != own:
            side = DomainSide(out_domain, name=f'{name}_output', namespace=namespace,
                              spin=False)
            self._sides.append(side)
            self.out_node = side.node
        # messages arrive on a thread other than the node's executor
        self.threaded_input = self.in_node is not node
        self.input_thread = (InputThread(self.in_node, name=f'{name}_input', on_batch=on_batch,
                                         on_idle=on_idle, wait_ns=wait_ns)
                             if threaded else None)
        self.sub: Subscription | None = None
        self.pub: Publisher | None = None
        self.qos: tuple[bool, bool] | None = None  # (reliable, transient_local) in use

    def start(self) -> None:
        """Start the input thread, if any."""
        if self.input_thread is not None:
            self.input_thread.start()

    def publishers_info(self, topic: str) -> list[Any]:
        """The publishers of ``topic`` as the input side's graph sees them."""
        return self.in_node.get_publishers_info_by_topic(topic)

    def connect(self, msg_type: type, *, input_topic: str, output_topic: str,
                qos: tuple[bool, bool]) -> None:
        """(Re)create both ends with ``qos`` = (reliable, transient_local).

        Mirroring the input's reliability and durability on both sides, the relay neither
        refuses a publisher nor promises subscribers more than the source gives.
        """
        reliable, latched = qos
        sub_qos = keep_last(_IN_DEPTH, reliable=reliable, latched=latched)
        pub_qos = keep_last(1 if latched else _OUT_DEPTH, reliable=reliable, latched=latched)
        if self.sub is not None:
            self.in_node.destroy_subscription(self.sub)
        pub = self.out_node.create_publisher(msg_type, output_topic, pub_qos)
        with self._lock:  # the releases publish under the lock
            old_pub, self.pub = self.pub, pub
            if old_pub is not None:
                self.out_node.destroy_publisher(old_pub)
        self.sub = self.in_node.create_subscription(
            msg_type, input_topic, self._on_message, sub_qos, raw=True)
        self.qos = qos
        if self.input_thread is not None:
            self.input_thread.watch(self.sub)  # the input thread waits on the new one

    def _on_message(self, raw: bytes) -> None:
        """The subscription callback (no input thread): this message and what else waits."""
        batch = [raw]
        try:
            if self.sub is not None:
                take_batch(self.sub, batch)
        except InvalidHandle:  # the subscription is being replaced (QoS change)
            pass
        self._on_batch(batch)

    def close(self) -> None:
        """End the input thread, destroy the helper nodes and the other domains' Contexts."""
        if self.input_thread is not None:
            self.input_thread.stop()
        if self._own_input_node:
            self.in_node.destroy_node()
            self._own_input_node = False
        for side in self._sides:
            side.close()
        self._sides.clear()
