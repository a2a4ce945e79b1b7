"""A Foxglove WebSocket server (aiohttp, a thread of its own) with bounded per-client state.

It serves :mod:`ispace_foxglove.protocol` to clients that pass the handshake policy of
:mod:`ispace_foxglove.origins` (refused with HTTP 403 before the WebSocket opens) and offer
a subprotocol of :data:`~ispace_foxglove.protocol.SUBPROTOCOLS` (HTTP 400 otherwise). What
one client may hold is bounded (:class:`~ispace_foxglove.connection.Limits`): the clients at
once, the channels one client advertises, the size of one message, and what waits to be sent
to it (:class:`~ispace_foxglove.connection.Connection`; a client whose control messages pile
up is closed as too slow). All state of a client goes with its connection. Every client
message is handled on its own: whatever it holds is a refusal (a warning status to that
client and :meth:`Listener.on_refused`), never the end of the server. The owner (the bridge
node) adds channels, logs messages and sends statuses from its own thread; the server calls
its :class:`Listener` on the server's thread.
"""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import logging
import threading
import time
from collections.abc import Callable, Coroutine, Iterable
from dataclasses import dataclass, field
from typing import Any

from aiohttp import WSCloseCode, WSMsgType, web

from ispace_foxglove import protocol as fp
from ispace_foxglove.connection import CLOSE_TIMEOUT, Connection, Limits
from ispace_foxglove.handoff import Listener
from ispace_foxglove.origins import HandshakePolicy

_log = logging.getLogger(__name__)
START_TIMEOUT = 10.0  # [s] for the server to listen, or to stop
HEARTBEAT = 30.0  # [s] between pings; a client that does not answer within half is dropped



@dataclass
class _Served:
    """A channel with its ``advertise`` entry and its subscribers (client id -> sub id)."""

    channel: fp.Channel
    entry: dict[str, Any]
    subscribers: dict[int, int] = field(default_factory=dict)


class FoxgloveServer:
    """The server on ``host``:``port`` (0: any free port, see :attr:`port`), started at once.

    :param allowed_origins: origins taken beside none and loopback (:mod:`origins`).
    :raises OSError: the server cannot listen there.
    :raises ValueError: an allowed origin is not ``scheme://host[:port]``.
    """

    def __init__(self, listener: Listener, *, name: str, host: str = '127.0.0.1',
                 port: int = 8765, allowed_origins: Iterable[str] = (),
                 capabilities: Iterable[str] = ('clientPublish',),
                 encodings: Iterable[str] = ('cdr', 'json'),
                 limits: Limits | None = None) -> None:
        self._listener = listener
        self.name, self.host = name, host
        self.limits = limits or Limits()
        self._origins = tuple(allowed_origins)
        HandshakePolicy.of(host, 0, self._origins)  # bad origins fail before binding
        self._capabilities, self._encodings = list(capabilities), list(encodings)
        self._session = str(time.time_ns() // 1_000_000)
        self._policy: HandshakePolicy | None = None
        self._channels: dict[int, _Served] = {}
        self._clients: dict[int, Connection] = {}
        self._tasks: set[asyncio.Task[None]] = set()  # closes under way
        self._channel_ids = itertools.count(1)
        self._client_ids = itertools.count(1)
        self._ids_lock = threading.Lock()
        self._loop = asyncio.new_event_loop()
        self._stop: asyncio.Event | None = None
        self._ready = threading.Event()
        self._error: BaseException | None = None
        self.port = 0
        self._thread = threading.Thread(target=self._run, args=(port,), daemon=True,
                                        name='ispace-foxglove-server')
        self._thread.start()
        if not self._ready.wait(START_TIMEOUT):
            self.stop()
            raise OSError(f'the server did not listen within {START_TIMEOUT:g} s')
        if self._error is not None:
            self._thread.join(START_TIMEOUT)
            raise self._error

    # The server's thread ------------------------------------------------------------------

    def _run(self, port: int) -> None:
        asyncio.set_event_loop(self._loop)
        try:
            self._loop.run_until_complete(self._serve(port))
        except BaseException as exc:
            self._error = exc
        finally:
            self._ready.set()
            self._loop.close()

    async def _serve(self, port: int) -> None:
        self._stop = asyncio.Event()
        app = web.Application()
        app.router.add_get('/{tail:.*}', self._handle)
        app.on_shutdown.append(self._close_all)
        runner = web.AppRunner(app, handle_signals=False, access_log=None,
                               shutdown_timeout=CLOSE_TIMEOUT)
        await runner.setup()
        try:
            site = web.TCPSite(runner, self.host, port)
            await site.start()
            addresses = runner.addresses
            self.port = int(addresses[0][1]) if addresses else port
            self._policy = HandshakePolicy.of(self.host, self.port, self._origins)
            self._ready.set()
            await self._stop.wait()
        finally:
            await runner.cleanup()

    async def _close_all(self, app: web.Application) -> None:
        await asyncio.gather(*(c.close(WSCloseCode.GOING_AWAY, 'server stopping')
                               for c in list(self._clients.values())))

    def _refused(self, client: int | None, reason: str, text: str) -> None:
        try:
            self._listener.on_refused(client, reason, text)
        except Exception:  # the owner's bug must not end a connection
            _log.exception('the listener failed on a refusal')

    async def _handle(self, request: web.Request) -> web.StreamResponse:
        """One HTTP request: a WebSocket when the handshake passes, else 403, 400 or 426."""
        assert self._policy is not None
        refusal = self._policy.refusal(request.headers.getall('Origin', []),
                                       request.headers.getall('Host', []))
        if refusal is not None:
            self._refused(None, *refusal)
            return web.Response(status=403, text=f'refused: {refusal[1]}\n')
        ws = web.WebSocketResponse(
            protocols=fp.SUBPROTOCOLS, compress=False, heartbeat=HEARTBEAT,
            timeout=CLOSE_TIMEOUT,
            # aiohttp cuts a message at twice our bound before buffering it; ours is the
            # one with a close reason (see _receive).
            max_msg_size=2 * (self.limits.max_data_bytes + fp.CLIENT_DATA_HEADER))
        ready = ws.can_prepare(request)
        if not ready.ok:
            return web.Response(status=426, headers={'Upgrade': 'websocket'},
                                text='a Foxglove WebSocket server: open it in Foxglove '
                                     '("Foxglove WebSocket" connection)\n')
        if ready.protocol is None:
            self._refused(None, fp.NO_SUBPROTOCOL, 'a handshake without a Foxglove subprotocol')
            return web.Response(status=400, text='offer the WebSocket subprotocol '
                                                 f'{fp.SUBPROTOCOLS[0]}\n')
        await ws.prepare(request)
        if len(self._clients) >= self.limits.max_clients:
            text = f'too many clients: this server serves at most {self.limits.max_clients}'
            self._refused(None, fp.TOO_MANY_CLIENTS, text)
            with contextlib.suppress(Exception):
                await ws.send_str(fp.status(fp.ERROR, f'refused: {text}'))
            with contextlib.suppress(Exception):
                await asyncio.wait_for(ws.close(code=WSCloseCode.TRY_AGAIN_LATER,
                                                message=text.encode()), CLOSE_TIMEOUT)
            return ws
        with self._ids_lock:
            cid = next(self._client_ids)
        client = Connection(cid, ws, request, self.limits)
        self._clients[cid] = client
        writer = asyncio.create_task(client.write())
        try:
            self._queue(client, fp.server_info(self.name, self._capabilities,
                                               self._encodings, self._session))
            if self._channels:
                self._queue(client, fp.advertise([s.entry for s in self._channels.values()]))
            await self._receive(client)
        finally:
            del self._clients[cid]
            for chan in client.subscriptions.values():
                served = self._channels.get(chan)
                if served is not None:
                    served.subscribers.pop(cid, None)
                    try:
                        self._listener.on_unsubscribe(cid, served.channel.topic)
                    except Exception:  # the owner's bug must not stop this cleanup
                        _log.exception('the listener failed on an unsubscribe')
            writer.cancel()
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await writer
            if client.sending and request.transport is not None:
                request.transport.abort()  # stuck on a client that reads nothing
        return ws

    async def _receive(self, client: Connection) -> None:
        """Handle the client's messages, one at a time, until its connection ends."""
        ws = client.ws
        while not ws.closed and not client.closing:
            msg = await ws.receive()
            if msg.type in (WSMsgType.CLOSE, WSMsgType.CLOSING, WSMsgType.CLOSED):
                return
            if msg.type == WSMsgType.ERROR:
                code = getattr(msg.data, 'code', None)  # aiohttp's WebSocketError
                reason = fp.TOO_LARGE if code == WSCloseCode.MESSAGE_TOO_BIG else fp.BAD_FRAME
                self._refused(client.id, reason, f'client {client.id} closed: '
                                                 f'{fp.short(str(msg.data), 100)}')
                return
            try:
                if msg.type == WSMsgType.TEXT:
                    size = len(msg.data.encode('utf-8', 'surrogatepass'))
                    if size > self.limits.max_text_bytes:
                        await self._close_too_large(client, 'text', size,
                                                    self.limits.max_text_bytes)
                        return
                    self._dispatch(client, fp.parse_text(msg.data))
                elif msg.type == WSMsgType.BINARY:
                    size = len(msg.data) - fp.CLIENT_DATA_HEADER
                    if size > self.limits.max_data_bytes:
                        await self._close_too_large(client, 'client message data', size,
                                                    self.limits.max_data_bytes)
                        return
                    self._dispatch(client, fp.parse_binary(msg.data))
            except fp.ProtocolError as exc:
                self._refuse(client, exc.reason, str(exc))
            except Exception as exc:  # a bug on one message: that message is dropped
                _log.exception('client %d: a message failed', client.id)
                self._refuse(client, fp.INTERNAL_ERROR, f'a message failed: {type(exc).__name__}')

    async def _close_too_large(self, client: Connection, what: str, size: int, limit: int) -> None:
        text = f'{what} of {size} bytes is over the {limit} byte limit'
        self._refused(client.id, fp.TOO_LARGE, f'client {client.id} closed: {text}')
        await client.close(WSCloseCode.MESSAGE_TOO_BIG, text)

    def _later(self, job: Coroutine[Any, Any, None]) -> None:
        """Run ``job`` as a task of its own, kept until it ends."""
        task = asyncio.get_running_loop().create_task(job)
        self._tasks.add(task)
        task.add_done_callback(self._tasks.discard)

    def _queue(self, client: Connection, text: str, *, is_status: bool = False) -> None:
        """Queue a control message; a client that reads too slowly is closed."""
        if not client.queue_text(text, is_status=is_status):
            self._refused(client.id, fp.TOO_SLOW, f'client {client.id} closed: it reads too '
                                               'slowly')
            self._later(client.close(WSCloseCode.POLICY_VIOLATION,
                                     'too slow: control messages piled up'))

    def _refuse(self, client: Connection, reason: str, text: str) -> None:
        """Count a refused message and tell its client with a warning status."""
        self._refused(client.id, reason, text)
        self._queue(client, fp.status(fp.WARNING, f'refused: {text}'), is_status=True)

    def _dispatch(self, client: Connection, msg: fp.ClientMessage) -> None:
        if isinstance(msg, fp.ClientData):
            channel = client.channels.get(msg.channel)
            if channel is None:
                self._refuse(client, fp.UNKNOWN_CHANNEL, f'a message on channel {msg.channel}, '
                                                      'which this client did not advertise, '
                                                      'is dropped')
                return
            self._listener.on_message_data(client.id, channel, msg.payload)
            return
        if self._listener.pending() > self.limits.max_pending_events:
            self._refused(client.id, fp.BUSY, f'client {client.id} closed: too many requests '
                                           'waiting')
            self._later(client.close(WSCloseCode.TRY_AGAIN_LATER,
                                     'the server is busy: too many requests waiting'))
            return
        if isinstance(msg, fp.Subscribe):
            for sub, chan in msg.subscriptions:
                self._subscribe(client, sub, chan)
        elif isinstance(msg, fp.Unsubscribe):
            for sub in msg.ids:
                self._unsubscribe(client, sub)
        elif isinstance(msg, fp.Advertise):
            for channel in msg.channels:
                self._client_advertise(client, channel)
        else:
            for chan in msg.ids:
                if client.channels.pop(chan, None) is None:
                    self._refuse(client, fp.BAD_MESSAGE, f'unadvertise of channel {chan}, '
                                                         'which this client does not advertise')

    def _subscribe(self, client: Connection, sub: int, chan: int) -> None:
        served = self._channels.get(chan)
        if sub in client.subscriptions:
            self._refuse(client, fp.BAD_SUBSCRIPTION, f'subscription id {sub} is in use')
        elif served is None:
            self._refuse(client, fp.BAD_SUBSCRIPTION, f'no channel {chan} to subscribe')
        elif client.id in served.subscribers:
            self._refuse(client, fp.BAD_SUBSCRIPTION, f'channel {chan} '
                                                   f'({fp.short(served.channel.topic)}) is '
                                                   'subscribed already')
        else:
            client.subscriptions[sub] = chan
            served.subscribers[client.id] = sub
            self._listener.on_subscribe(client.id, served.channel.topic)

    def _unsubscribe(self, client: Connection, sub: int) -> None:
        chan = client.subscriptions.pop(sub, None)
        if chan is None:
            self._refuse(client, fp.BAD_SUBSCRIPTION, f'no subscription {sub} to unsubscribe')
            return
        client.purge(chan)
        served = self._channels.get(chan)
        if served is not None:
            served.subscribers.pop(client.id, None)
            self._listener.on_unsubscribe(client.id, served.channel.topic)

    def _client_advertise(self, client: Connection, channel: fp.ClientChannel) -> None:
        if channel.id in client.channels:
            self._refuse(client, fp.BAD_MESSAGE, f'channel {channel.id} is advertised already')
        elif len(client.channels) >= self.limits.max_client_channels:
            self._refuse(client, fp.TOO_MANY_CHANNELS,
                         f'{fp.short(channel.topic)}: a client may advertise at most '
                         f'{self.limits.max_client_channels} channels at once (unadvertise '
                         'some first)')
        else:
            client.channels[channel.id] = channel
            self._listener.on_client_advertise(client.id, channel)

    # The owner's thread -------------------------------------------------------------------

    def _call(self, fn: Callable[..., None], *args: Any) -> None:
        """Run ``fn(*args)`` on the server's thread (dropped once it stopped)."""
        with contextlib.suppress(RuntimeError):  # the loop is closed
            self._loop.call_soon_threadsafe(fn, *args)

    def add_channel(self, channel: fp.Channel) -> int:
        """Advertise ``channel`` to every client; its id."""
        with self._ids_lock:
            chan = next(self._channel_ids)
        self._call(self._add, chan, channel)
        return chan

    def _add(self, chan: int, channel: fp.Channel) -> None:
        entry = fp.channel_json(chan, channel.topic, channel.encoding, channel.schema_name,
                                channel.schema, channel.schema_encoding, channel.metadata)
        self._channels[chan] = _Served(channel, entry)
        text = fp.advertise([entry])
        for client in self._clients.values():
            self._queue(client, text)

    def remove_channel(self, chan: int) -> None:
        """Unadvertise channel ``chan``; its subscriptions end (the owner is not told)."""
        self._call(self._remove, chan)

    def _remove(self, chan: int) -> None:
        served = self._channels.pop(chan, None)
        if served is None:
            return
        text = fp.unadvertise([chan])
        for client in self._clients.values():
            sub = served.subscribers.get(client.id)
            if sub is not None:
                client.subscriptions.pop(sub, None)
                client.purge(chan)
            self._queue(client, text)

    def log(self, chan: int, payload: bytes, time_ns: int, client: int | None = None) -> None:
        """Send ``payload`` on channel ``chan`` to its subscribers (or to ``client`` only)."""
        self._call(self._send, chan, payload, time_ns, client)

    def _send(self, chan: int, payload: bytes, time_ns: int, only: int | None) -> None:
        served = self._channels.get(chan)
        if served is None:
            return
        for cid, sub in served.subscribers.items():
            client = self._clients.get(cid)
            if client is not None and (only is None or only == cid):
                client.queue_data(chan, fp.message_data(sub, time_ns, payload))

    def send_status(self, client: int | None, level: int, text: str) -> None:
        """A status to ``client`` (``None``: every client)."""
        self._call(self._status, client, level, text)

    def _status(self, only: int | None, level: int, text: str) -> None:
        msg = fp.status(level, text)
        for cid, client in self._clients.items():
            if only is None or only == cid:
                self._queue(client, msg, is_status=True)

    def client_states(self) -> list[dict[str, int]]:
        """What each client holds now (ids, counts, queue sizes), for tests and diagnostics."""
        async def snapshot() -> list[dict[str, int]]:
            return [c.state() for c in self._clients.values()]
        try:
            future = asyncio.run_coroutine_threadsafe(snapshot(), self._loop)
        except RuntimeError:  # stopped
            return []
        return future.result(START_TIMEOUT)

    def stop(self) -> None:
        """Close every client (going away) and stop serving; idempotent."""
        stop = self._stop
        if stop is not None:
            with contextlib.suppress(RuntimeError):
                self._loop.call_soon_threadsafe(stop.set)
        self._thread.join(START_TIMEOUT)
