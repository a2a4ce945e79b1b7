"""The console's web server: the page, its assets and one WebSocket per client (aiohttp).

``/`` is the package's ``static/index.html``, ``/static/<file>`` its assets (nothing comes
from the internet), ``/ws`` the WebSocket of the protocol in :mod:`ispace_console.protocol`
and README.md ("Operator console"). Every request must name the console in its ``Host``,
``/ws`` must come from the console's own page (``Origin``), and with a token ``/`` and
``/ws`` need ``?token=T``: else 403 with a short text, before any WebSocket opens (the
rules: :mod:`ispace_console.access`). Each client gets ``hello``, then every item of the
:class:`~ispace_console.hub.Hub` newer than it has been sent (the newest only: a slow client
skips frames rather than queueing them): ``map``, ``field`` and ``state`` as JSON, the view
and the edge map as binary messages. Its requests are parsed here, refused at once when
malformed, else handed to the ROS side and answered with its ``ack`` or ``refused``;
whatever a client sends, the socket keeps being served, except a message over
:data:`MAX_READ` (closed: 1009, message too big) or a text frame that is not UTF-8 (1007,
as RFC 6455 asks).
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import threading
from collections.abc import Awaitable, Callable, Hashable, Iterable
from pathlib import Path
from typing import Any
from urllib.parse import quote

from aiohttp import WSCloseCode, WSMsgType, web

from ispace_console.access import Access, Local
from ispace_console.hosts import normal_name
from ispace_console.hub import Hub, Requests
from ispace_console.protocol import Limits, Refusal, pack_binary, parse_request

_log = logging.getLogger(__name__)
STATIC = Path(__file__).resolve().parent / 'static'
REPLY_TIMEOUT = 10.0  # [s] the ROS side has to answer a request
# [bytes] the longest client message read (aiohttp's default); a longer one closes the socket
# (1009). Those over the protocol's MAX_MESSAGE and up to this are refused, the socket kept.
MAX_READ = 4 << 20
Handler = Callable[[web.Request], Awaitable[web.StreamResponse]]
# the order items go out in when several are new: a frame is drawn on its map
_ORDER = {'map': 0, 'edges': 1, 'field': 2, 'state': 3, 'frame': 4}


def _kind(key: Hashable) -> str:
    return key[0] if isinstance(key, tuple) else str(key)


class ConsoleServer:
    """The aiohttp application of the console.

    :param mode: ``world`` (a loop run here) or ``attach``.
    :param token: needed in the URL of ``/`` and ``/ws`` when not None (never empty).
    :param host: the address it is served on: the ``Host`` names it answers to follow.
    :param allowed_hosts: more names it answers to: (name, None) with its own port, or
        (name, port) as they are (``--allowed-host``).
    :raises ValueError: an empty token.
    """

    def __init__(self, hub: Hub, requests: Requests, *, robots: list[str], mode: str,
                 world: str | None, limits: Limits, token: str | None = None,
                 static: Path = STATIC, host: str = '127.0.0.1',
                 allowed_hosts: Iterable[tuple[str, int | None]] = ()) -> None:
        self.hub, self.requests = hub, requests
        self.robots, self.mode, self.world = list(robots), mode, world
        self.limits, self.token, self.static = limits, token, static
        self.host, self.allowed_hosts = host, list(allowed_hosts)
        self.access = Access.bound_to(host, allowed=self.allowed_hosts, token=token)
        self.sockets: set[web.WebSocketResponse] = set()  # the clients connected now

    def app(self) -> web.Application:
        """The application: ``/``, ``/static``, ``/ws``, each behind the Host check."""
        app = web.Application(middlewares=[self._check_host])
        app.router.add_get('/', self._index)
        app.router.add_get('/ws', self._ws)
        if self.static.is_dir():
            app.router.add_static('/static', self.static)
        app.on_shutdown.append(self._close_sockets)
        return app

    async def _close_sockets(self, app: web.Application) -> None:
        """Close every client's WebSocket (going away), so the server stops at once."""
        for ws in list(self.sockets):
            with contextlib.suppress(Exception):
                await ws.close(code=WSCloseCode.GOING_AWAY, message=b'server stopping')

    @staticmethod
    def _local(request: web.Request) -> Local | None:
        """(address, port) the request came in at; None when its connection is gone."""
        sockname = request.get_extra_info('sockname')
        if not isinstance(sockname, tuple) or len(sockname) < 2:
            return None
        return str(sockname[0]), int(sockname[1])

    @web.middleware
    async def _check_host(self, request: web.Request, handler: Handler) -> web.StreamResponse:
        """Refuse (403) a request whose Host is not a name of this console: DNS rebinding."""
        refusal = self.access.host_refusal(request.headers.getall('Host', []),
                                           self._local(request))
        if refusal is not None:
            raise web.HTTPForbidden(text=refusal)
        return await handler(request)

    def _allowed(self, request: web.Request) -> bool:
        return self.access.token_ok(request.query.get('token'))

    async def _index(self, request: web.Request) -> web.StreamResponse:
        if not self._allowed(request):
            raise web.HTTPForbidden(text='this console needs its token: open the URL it '
                                         'printed (…/?token=…)')
        page = self.static / 'index.html'
        if not page.is_file():
            raise web.HTTPNotFound(text=f'{page} is missing: the package is not installed '
                                        'whole')
        return web.FileResponse(page, headers={'Cache-Control': 'no-cache'})

    def hello(self) -> dict[str, Any]:
        """The first message to a client."""
        state = self.hub.get('state')
        stopped = bool(state[1].get('stopped', False)) if state is not None else False
        return {'type': 'hello', 'robots': self.robots, 'mode': self.mode,
                'world': self.world, 'stopped': stopped}

    async def _ws(self, request: web.Request) -> web.StreamResponse:
        if not self._allowed(request):
            raise web.HTTPForbidden(text='a token is needed: /ws?token=…')
        refusal = self.access.origin_refusal(request.headers.getall('Origin', []),
                                             self._local(request))
        if refusal is not None:
            raise web.HTTPForbidden(text=refusal)
        ws = web.WebSocketResponse(heartbeat=20.0, max_msg_size=MAX_READ)
        await ws.prepare(request)
        loop = asyncio.get_running_loop()
        wake = asyncio.Event()
        lock = asyncio.Lock()  # one message at a time on the socket

        def notify() -> None:
            with contextlib.suppress(RuntimeError):  # the loop closed meanwhile
                loop.call_soon_threadsafe(wake.set)
        remove = self.hub.listen(notify)
        self.sockets.add(ws)
        sender: asyncio.Task[None] | None = None
        try:
            async with lock:
                await ws.send_json(self.hello())
            sender = asyncio.create_task(self._send_loop(ws, wake, lock))
            async for msg in ws:
                if msg.type == WSMsgType.TEXT:
                    reply = await self._answer(msg.data)
                elif msg.type == WSMsgType.BINARY:
                    reply = Refusal('message', f'binary message of {len(msg.data)} bytes '
                                               'refused: send JSON text').as_json()
                else:  # ERROR: aiohttp closes the socket (too big: 1009, not UTF-8: 1007)
                    if msg.type == WSMsgType.ERROR:
                        _log.info('client WebSocket closed: %s', msg.data)
                    continue
                async with lock:
                    await ws.send_json(reply)
        finally:
            remove()
            self.sockets.discard(ws)
            if sender is not None:
                sender.cancel()
                with contextlib.suppress(asyncio.CancelledError, ConnectionError):
                    await sender
        return ws

    async def _answer(self, text: str) -> dict[str, Any]:
        """The reply to one client message; a failure here is a refusal, never the socket's end."""
        try:
            return await self._reply(text)
        except Exception as exc:  # a bug behind the parser: the client is told, the socket kept
            _log.exception('reply to a client message failed')
            return Refusal('message', f'internal error: {type(exc).__name__}').as_json()

    async def _reply(self, text: str) -> dict[str, Any]:
        request = parse_request(text, self.robots, self.limits)
        if isinstance(request, Refusal):
            return request.as_json()
        kind = type(request).__name__.removesuffix('Request').lower()
        try:
            return await asyncio.wait_for(asyncio.wrap_future(self.requests.submit(request)),
                                          REPLY_TIMEOUT)
        except asyncio.TimeoutError:
            return Refusal(kind, f'no answer from the loop within {REPLY_TIMEOUT:g} s (is it '
                                 'running?)').as_json()

    async def _send_loop(self, ws: web.WebSocketResponse, wake: asyncio.Event,
                         lock: asyncio.Lock) -> None:
        sent: dict[Hashable, int] = {}
        loop = asyncio.get_running_loop()
        while not ws.closed:
            versions = self.hub.versions()
            new = sorted((k for k, v in versions.items() if v > sent.get(k, 0)),
                         key=lambda k: _ORDER.get(_kind(k), 9))
            if not new:
                await wake.wait()
                wake.clear()
                continue
            for key in new:
                try:
                    got = await loop.run_in_executor(None, self.hub.get, key)
                except Exception as exc:  # a frame that does not convert: skip this one
                    sent[key] = versions[key]
                    _log.warning('%s version %d not sent: %r', key, versions[key], exc)
                    continue
                if got is None:
                    continue
                version, value = got
                sent[key] = version
                message = self._message(key, version, value)
                if message is None:
                    continue
                async with lock:
                    if ws.closed:
                        return
                    if isinstance(message, bytes):
                        await ws.send_bytes(message)
                    else:
                        await ws.send_json(message)

    @staticmethod
    def _message(key: Hashable, version: int, value: Any) -> bytes | dict[str, Any] | None:
        kind = _kind(key)
        robot = key[1] if isinstance(key, tuple) else None
        if value is None:
            return None
        if kind == 'frame':
            return pack_binary({'kind': 'frame', 'robot': robot, 'seq': version,
                                'mime': 'image/jpeg'}, value)
        if kind == 'edges':
            return pack_binary({'kind': 'edges', 'robot': robot, 'mime': 'image/png'}, value)
        return dict(value)


async def serve(app: web.Application, host: str, port: int, stop: asyncio.Event,
                started: Any = None) -> None:
    """Serve ``app`` on ``host:port`` until ``stop`` is set.

    :param started: called with the bound port once listening (port 0: any free port).
    """
    runner = web.AppRunner(app, handle_signals=False)
    await runner.setup()
    try:
        site = web.TCPSite(runner, host, port)
        await site.start()
        addresses = runner.addresses  # (host, port, ...) of each socket bound
        bound = int(addresses[0][1]) if addresses else port
        if started is not None:
            started(bound)
        await stop.wait()
    finally:
        await runner.cleanup()


def page_url(host: str, port: int, token: str | None) -> str:
    """The page's URL on ``host:port``, with the token (quoted) when there is one."""
    name = normal_name(host) or host
    shown = f'[{name}]' if ':' in name else name
    query = f'?token={quote(token, safe="")}' if token else ''
    return f'http://{shown}:{port}/{query}'


class ServerThread:
    """The console's server in a thread of its own (tests, and tools that keep the main one).

    :ivar port: the port it listens on; :ivar url: its page's URL (with the token).
    """

    def __init__(self, app: web.Application, host: str = '127.0.0.1', port: int = 0,
                 token: str | None = None) -> None:
        self._ready = threading.Event()
        self._loop = asyncio.new_event_loop()
        self._stop: asyncio.Event | None = None
        self.port = 0
        self.error: BaseException | None = None

        def run() -> None:
            asyncio.set_event_loop(self._loop)
            self._stop = asyncio.Event()

            def started(bound: int) -> None:
                self.port = bound
                self._ready.set()
            try:
                self._loop.run_until_complete(serve(app, host, port, self._stop, started))
            except BaseException as exc:
                self.error = exc
                self._ready.set()
            finally:
                self._loop.close()

        self._thread = threading.Thread(target=run, name='ispace-console-web', daemon=True)
        self._thread.start()
        if not self._ready.wait(10.0) or self.error is not None:
            raise RuntimeError(f'the console server did not start: {self.error!r}')
        self.url = page_url(host, self.port, token)

    def close(self) -> None:
        """Stop serving and join the thread."""
        if self._stop is not None and not self._loop.is_closed():
            stop = self._stop
            with contextlib.suppress(RuntimeError):
                self._loop.call_soon_threadsafe(stop.set)
        self._thread.join(timeout=10.0)
