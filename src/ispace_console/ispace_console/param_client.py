"""Other nodes' parameters read and set through their services, never blocking (glue).

``rcl_interfaces`` GetParameters / SetParameters of ``<node>/get_parameters`` and
``<node>/set_parameters``, called asynchronously from the executor thread; each call has a
deadline checked by :meth:`ParamClient.poll`, so a node that is gone or busy gives an
answer (an error) instead of a request that waits forever.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from rcl_interfaces.srv import GetParameters, SetParameters
from rclpy.node import Node
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.task import Future

CALL_TIMEOUT = 3.0  # [s] a parameter service has to answer

# The reply of a set: None when every value was taken, else why not.
SetDone = Callable[[str | None], None]
# The reply of a get: {name: value}, or None with the error.
GetDone = Callable[[dict[str, Any] | None, str | None], None]


class ParamClient:
    """Parameter calls to any node of the graph from ``node``, with deadlines."""

    def __init__(self, node: Node, timeout: float = CALL_TIMEOUT) -> None:
        self.node = node
        self.timeout = timeout
        self._clients: dict[tuple[str, str], Any] = {}
        # (future, deadline, client, what to call on timeout)
        self._pending: list[tuple[Future, float, Any, Callable[[str], None]]] = []

    def _client(self, srv: Any, fqn: str, suffix: str) -> Any:
        key = (fqn, suffix)
        if key not in self._clients:
            self._clients[key] = self.node.create_client(srv, f'{fqn}/{suffix}')
        return self._clients[key]

    def ready(self, fqn: str) -> bool:
        """Whether ``fqn``'s parameter services are there."""
        return bool(self._client(GetParameters, fqn, 'get_parameters').service_is_ready()
                    and self._client(SetParameters, fqn, 'set_parameters').service_is_ready())

    def _call(self, client: Any, request: Any, fqn: str, on_reply: Callable[[Any], None],
              on_error: Callable[[str], None]) -> None:
        if not client.service_is_ready():
            on_error(f'{fqn} has no parameter service (is it running?)')
            return
        fut = client.call_async(request)
        entry = (fut, time.monotonic() + self.timeout, client, on_error)
        self._pending.append(entry)

        def done(f: Future) -> None:
            if entry not in self._pending:
                return  # timed out already
            self._pending.remove(entry)
            if f.cancelled() or f.exception() is not None:
                on_error(f'{fqn}: {f.exception() or "cancelled"}')
            else:
                on_reply(f.result())
        fut.add_done_callback(done)

    def set(self, fqn: str, values: dict[str, Any], on_done: SetDone) -> None:
        """Set ``values`` on node ``fqn``; ``on_done(None)`` or ``on_done(reason)``."""
        request = SetParameters.Request(
            parameters=[Parameter(k, value=v).to_parameter_msg() for k, v in values.items()])

        def reply(result: Any) -> None:
            bad = [f'{k}: {r.reason or "refused"}'
                   for k, r in zip(values, result.results, strict=False) if not r.successful]
            on_done(f'{fqn} refused {"; ".join(bad)}' if bad else None)
        self._call(self._client(SetParameters, fqn, 'set_parameters'), request, fqn, reply,
                   on_done)

    def get(self, fqn: str, names: list[str], on_done: GetDone) -> None:
        """Read ``names`` of node ``fqn``; ``on_done(values, None)`` or ``(None, error)``."""
        request = GetParameters.Request(names=names)

        def reply(result: Any) -> None:
            if len(result.values) != len(names):
                on_done(None, f'{fqn} did not return {", ".join(names)}')
                return
            on_done({n: parameter_value_to_python(v) for n, v in zip(names, result.values,
                                                                    strict=True)}, None)
        self._call(self._client(GetParameters, fqn, 'get_parameters'), request, fqn, reply,
                   lambda err: on_done(None, err))

    def poll(self) -> None:
        """Give up on the calls past their deadline (their callers get an error)."""
        now = time.monotonic()
        for entry in [e for e in self._pending if e[1] < now]:
            fut, _, client, on_error = entry
            self._pending.remove(entry)
            client.remove_pending_request(fut)
            on_error(f'no answer within {self.timeout:g} s')
