"""A Foxglove WebSocket server (aiohttp, a thread of its own) with bounded per-client state.

It serves :mod:`ispace_foxglove.protocol` to clients that pass the handshake policy of
:mod:`ispace_foxglove.origins` (refused with HTTP 403 before the WebSocket opens) and offer
a subprotocol of :data:`~ispace_foxglove.protocol.SUBPROTOCOLS` (HTTP 400 otherwise). What
one client may hold is bounded (:class:`Limits`): the clients at once, the channels one
client advertises, the size of one message, and what waits to be sent to it (message data
beyond its bound drops the oldest, statuses beyond theirs are dropped, control messages
beyond theirs close the client as too slow). All state of a client goes with its
connection. Every client message is handled on its own: whatever it holds is a refusal (a
warning status to that client and :meth:`Listener.on_refused`), never the end of the
server. The owner (the bridge node) adds channels, logs messages and sends statuses from
its own thread; the server calls its :class:`Listener` on the server's thread.
"""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import logging
import threading
import time
from collections import deque
from collections.abc import Callable, Coroutine, Iterable
from dataclasses import dataclass, field
from typing import Any, Protocol

from aiohttp import WSCloseCode, WSMsgType, web

from ispace_foxglove import protocol as fp
from ispace_foxglove.origins import HandshakePolicy

_log = logging.getLogger(__name__)
START_TIMEOUT = 10.0  # [s] for the server to listen, or to stop
CLOSE_TIMEOUT = 3.0  # [s] for a client to answer our close frame before the socket is cut
HEARTBEAT = 30.0  # [s] between pings; a client that does not answer within half is dropped

# Refusal reasons of the server (counted on diagnostics; the protocol module's too).
TOO_MANY_CLIENTS = 'too_many_clients'
TOO_MANY_CHANNELS = 'too_many_channels'
TOO_LARGE = 'too_large'
BAD_FRAME = 'bad_frame'
TOO_SLOW = 'too_slow'
BUSY = 'busy'
UNKNOWN_CHANNEL = 'unknown_channel'
BAD_SUBSCRIPTION = 'bad_subscription'
INTERNAL_ERROR = 'internal_error'
NO_SUBPROTOCOL = 'no_subprotocol'


@dataclass(frozen=True)
class Limits:
    """What one client may cost the server."""

    max_clients: int = 32  # connected at once; more are closed at once (1013)
    max_client_channels: int = 64  # advertised by one client at once; more refused
    max_data_bytes: int = 1 << 20  # payload of one client message data; more closes (1009)
    max_text_bytes: int = 1 << 16  # one JSON message; more closes (1009)
    max_queued_data: int = 256  # message data waiting for one client (oldest dropped)
    max_queued_bytes: int = 16 << 20  # their bytes
    max_queued_statuses: int = 64  # statuses waiting for one client (newer dropped)
    max_queued_control: int = 4096  # other JSON waiting for one client (more: too slow)
    max_pending_events: int = 4096  # client requests the owner has not taken yet (busy)


@dataclass(frozen=True)
class Channel:
    """A channel the server advertises (schema text as the ``schema`` field carries it)."""

    topic: str
    encoding: str
    schema_name: str
    schema: str
    schema_encoding: str
    metadata: dict[str, str] | None = None


class Listener(Protocol):
    """The owner's side: called on the server's thread, so it only queues and returns."""

    def pending(self) -> int:
        """Client requests queued and not yet taken (beyond a bound: the client is closed)."""

    def on_subscribe(self, client: int, topic: str) -> None:
        """A client subscribed the channel of ``topic``."""

    def on_unsubscribe(self, client: int, topic: str) -> None:
        """A client unsubscribed (or left) the channel of ``topic``."""

    def on_client_advertise(self, client: int, channel: fp.ClientChannel) -> None:
        """A client advertised a channel to publish on."""

    def on_message_data(self, client: int, channel: fp.ClientChannel, payload: bytes) -> None:
        """A client published ``payload`` on one of its channels."""

    def on_refused(self, client: int | None, reason: str, text: str) -> None:
        """The server refused a handshake or a client message (``client``: None before one)."""


@dataclass
class _Client:
    """One connection's state; all of it goes when the connection does."""

    id: int
    ws: web.WebSocketResponse
    request: web.BaseRequest
    subscriptions: dict[int, int] = field(default_factory=dict)  # sub id -> channel id
    channels: dict[int, fp.ClientChannel] = field(default_factory=dict)  # advertised by it
    control: deque[tuple[str, bool]] = field(default_factory=deque)  # (JSON, is a status)
    statuses: int = 0  # of control
    data: deque[tuple[int, bytes]] = field(default_factory=deque)  # (channel id, frame)
    data_bytes: int = 0
    dropped: int = 0  # message data dropped for a full queue
    dropped_statuses: int = 0
    wake: asyncio.Event = field(default_factory=asyncio.Event)
    sending: bool = False  # the writer is inside a send (a stuck one: cut at the end)
    closing: bool = False


@dataclass
class _Served:
    """A channel with its ``advertise`` entry and its subscribers (client id -> sub id)."""

    channel: Channel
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
        self._clients: dict[int, _Client] = {}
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
        await asyncio.gather(*(self._close(c, WSCloseCode.GOING_AWAY, 'server stopping')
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
            self._refused(None, NO_SUBPROTOCOL, 'a handshake without a Foxglove subprotocol')
            return web.Response(status=400, text='offer the WebSocket subprotocol '
                                                 f'{fp.SUBPROTOCOLS[0]}\n')
        await ws.prepare(request)
        if len(self._clients) >= self.limits.max_clients:
            text = f'too many clients: this server serves at most {self.limits.max_clients}'
            self._refused(None, TOO_MANY_CLIENTS, text)
            with contextlib.suppress(Exception):
                await ws.send_str(fp.status(fp.ERROR, f'refused: {text}'))
            with contextlib.suppress(Exception):
                await asyncio.wait_for(ws.close(code=WSCloseCode.TRY_AGAIN_LATER,
                                                message=text.encode()), CLOSE_TIMEOUT)
            return ws
        with self._ids_lock:
            cid = next(self._client_ids)
        client = _Client(cid, ws, request)
        self._clients[cid] = client
        writer = asyncio.create_task(self._write(client))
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

    async def _receive(self, client: _Client) -> None:
        """Handle the client's messages, one at a time, until its connection ends."""
        ws = client.ws
        while not ws.closed and not client.closing:
            msg = await ws.receive()
            if msg.type in (WSMsgType.CLOSE, WSMsgType.CLOSING, WSMsgType.CLOSED):
                return
            if msg.type == WSMsgType.ERROR:
                code = getattr(msg.data, 'code', None)  # aiohttp's WebSocketError
                reason = TOO_LARGE if code == WSCloseCode.MESSAGE_TOO_BIG else BAD_FRAME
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
                self._refuse(client, INTERNAL_ERROR, f'a message failed: {type(exc).__name__}')

    async def _close_too_large(self, client: _Client, what: str, size: int, limit: int) -> None:
        text = f'{what} of {size} bytes is over the {limit} byte limit'
        self._refused(client.id, TOO_LARGE, f'client {client.id} closed: {text}')
        await self._close(client, WSCloseCode.MESSAGE_TOO_BIG, text)

    def _later(self, job: Coroutine[Any, Any, None]) -> None:
        """Run ``job`` as a task of its own, kept until it ends."""
        task = asyncio.get_running_loop().create_task(job)
        self._tasks.add(task)
        task.add_done_callback(self._tasks.discard)

    async def _close(self, client: _Client, code: int, reason: str) -> None:
        """Close with ``code`` and ``reason``; cut the socket if the client does not answer."""
        client.closing = True
        with contextlib.suppress(Exception):
            await asyncio.wait_for(client.ws.close(code=code, message=reason.encode()[:123]),
                                   CLOSE_TIMEOUT)
        if not client.ws.closed and client.request.transport is not None:
            client.request.transport.abort()

    def _refuse(self, client: _Client, reason: str, text: str) -> None:
        """Count a refused message and tell its client with a warning status."""
        self._refused(client.id, reason, text)
        self._queue(client, fp.status(fp.WARNING, f'refused: {text}'), is_status=True)

    def _dispatch(self, client: _Client, msg: fp.ClientMessage) -> None:
        if isinstance(msg, fp.ClientData):
            channel = client.channels.get(msg.channel)
            if channel is None:
                self._refuse(client, UNKNOWN_CHANNEL, f'a message on channel {msg.channel}, '
                                                      'which this client did not advertise, '
                                                      'is dropped')
                return
            self._listener.on_message_data(client.id, channel, msg.payload)
            return
        if self._listener.pending() > self.limits.max_pending_events:
            self._refused(client.id, BUSY, f'client {client.id} closed: too many requests '
                                           'waiting')
            self._later(self._close(client, WSCloseCode.TRY_AGAIN_LATER,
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

    def _subscribe(self, client: _Client, sub: int, chan: int) -> None:
        served = self._channels.get(chan)
        if sub in client.subscriptions:
            self._refuse(client, BAD_SUBSCRIPTION, f'subscription id {sub} is in use')
        elif served is None:
            self._refuse(client, BAD_SUBSCRIPTION, f'no channel {chan} to subscribe')
        elif client.id in served.subscribers:
            self._refuse(client, BAD_SUBSCRIPTION, f'channel {chan} '
                                                   f'({fp.short(served.channel.topic)}) is '
                                                   'subscribed already')
        else:
            client.subscriptions[sub] = chan
            served.subscribers[client.id] = sub
            self._listener.on_subscribe(client.id, served.channel.topic)

    def _unsubscribe(self, client: _Client, sub: int) -> None:
        chan = client.subscriptions.pop(sub, None)
        if chan is None:
            self._refuse(client, BAD_SUBSCRIPTION, f'no subscription {sub} to unsubscribe')
            return
        self._purge(client, chan)
        served = self._channels.get(chan)
        if served is not None:
            served.subscribers.pop(client.id, None)
            self._listener.on_unsubscribe(client.id, served.channel.topic)

    def _client_advertise(self, client: _Client, channel: fp.ClientChannel) -> None:
        if channel.id in client.channels:
            self._refuse(client, fp.BAD_MESSAGE, f'channel {channel.id} is advertised already')
        elif len(client.channels) >= self.limits.max_client_channels:
            self._refuse(client, TOO_MANY_CHANNELS,
                         f'{fp.short(channel.topic)}: a client may advertise at most '
                         f'{self.limits.max_client_channels} channels at once (unadvertise '
                         'some first)')
        else:
            client.channels[channel.id] = channel
            self._listener.on_client_advertise(client.id, channel)

    # What goes out to a client ------------------------------------------------------------

    def _queue(self, client: _Client, text: str, *, is_status: bool = False) -> None:
        if client.closing:
            return
        if is_status:
            if client.statuses >= self.limits.max_queued_statuses:
                client.dropped_statuses += 1
                return
            client.statuses += 1
        elif len(client.control) - client.statuses >= self.limits.max_queued_control:
            self._refused(client.id, TOO_SLOW, f'client {client.id} closed: it reads too '
                                               'slowly')
            self._later(self._close(client, WSCloseCode.POLICY_VIOLATION,
                                    'too slow: control messages piled up'))
            return
        client.control.append((text, is_status))
        client.wake.set()

    def _queue_data(self, client: _Client, chan: int, frame: bytes) -> None:
        if client.closing:
            return
        client.data.append((chan, frame))
        client.data_bytes += len(frame)
        while len(client.data) > 1 and (len(client.data) > self.limits.max_queued_data
                                        or client.data_bytes > self.limits.max_queued_bytes):
            _, old = client.data.popleft()
            client.data_bytes -= len(old)
            client.dropped += 1
        client.wake.set()

    def _purge(self, client: _Client, chan: int) -> None:
        """Drop the message data of channel ``chan`` still waiting for ``client``."""
        kept = deque(item for item in client.data if item[0] != chan)
        client.data_bytes = sum(len(frame) for _, frame in kept)
        client.data = kept

    async def _write(self, client: _Client) -> None:
        """Send the client's queue: control messages first, then message data."""
        ws = client.ws
        try:
            while not ws.closed:
                if client.control:
                    text, is_status = client.control.popleft()
                    client.statuses -= is_status
                    client.sending = True
                    await ws.send_str(text)
                elif client.data:
                    _, frame = client.data.popleft()
                    client.data_bytes -= len(frame)
                    client.sending = True
                    await ws.send_bytes(frame)
                else:
                    client.wake.clear()
                    await client.wake.wait()
                client.sending = False
        except (ConnectionError, RuntimeError) as exc:  # the connection went meanwhile
            _log.debug('client %d: sending stopped: %r', client.id, exc)

    # The owner's thread -------------------------------------------------------------------

    def _call(self, fn: Callable[..., None], *args: Any) -> None:
        """Run ``fn(*args)`` on the server's thread (dropped once it stopped)."""
        with contextlib.suppress(RuntimeError):  # the loop is closed
            self._loop.call_soon_threadsafe(fn, *args)

    def add_channel(self, channel: Channel) -> int:
        """Advertise ``channel`` to every client; its id."""
        with self._ids_lock:
            chan = next(self._channel_ids)
        self._call(self._add, chan, channel)
        return chan

    def _add(self, chan: int, channel: Channel) -> None:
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
                self._purge(client, chan)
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
                self._queue_data(client, chan, fp.message_data(sub, time_ns, payload))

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
            return [{'id': c.id, 'subscriptions': len(c.subscriptions),
                     'channels': len(c.channels), 'queued_data': len(c.data),
                     'queued_bytes': c.data_bytes, 'queued_control': len(c.control),
                     'dropped': c.dropped, 'dropped_statuses': c.dropped_statuses}
                    for c in self._clients.values()]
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
