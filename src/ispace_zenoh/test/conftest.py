"""Fixtures of the TLS tests: certificates, Zenoh peers on loopback, an eavesdropping proxy.

``tls_certs``: a directory per module with two deployments of ``ispace certs`` of distinct
CAs, ``main`` and ``other``, each with the same ends: the sites
``site-alpha`` and ``site-beta``, the NC ``nc-omega``, the router ``router-x`` and
``intruder``, an NC-role end the CA signed but no access control grants anything. The
files of end ``name`` of deployment ``d`` are ``TlsFiles.in_dir(root / d / name)``.
``peers``: opens Zenoh peers that reach only their own endpoints, closed at the test's end.
``eavesdropper``: a :class:`RecordingProxy` to a port, closed at the test's end.
"""

from __future__ import annotations

import asyncio
import json
import queue
import socket
import threading
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import pytest
import zenoh

from ispace_zenoh import certs


def config(settings: Mapping[str, object], *, listen: Sequence[str] = (),
           connect: Sequence[str] = ()) -> zenoh.Config:
    """A peer reaching only its own endpoints (no scouting), with ``settings`` on top."""
    c = zenoh.Config()
    base: dict[str, object] = {
        'mode': 'peer', 'scouting/multicast/enabled': False,
        'scouting/gossip/enabled': False, 'listen/endpoints': list(listen),
        'connect/endpoints': list(connect), 'timestamping/enabled': True,
        # retry fast, so that a refused connection is tried several times in REFUSED_WAIT
        'connect/retry': {'period_init_ms': 100, 'period_max_ms': 200,
                          'period_increase_factor': 2}}
    for key, value in {**base, **settings}.items():
        c.insert_json5(key, json.dumps(value))
    return c


class Peers:
    """Sessions opened in a test, closed at its end."""

    # How long a connection that must fail is given to succeed: several connect attempts.
    REFUSED_WAIT = 1.0
    # How long a connection that must work is given.
    DEADLINE = 10.0

    def __init__(self) -> None:
        self.sessions: list[zenoh.Session] = []
        self.subscribers: list[Any] = []

    def open(self, settings: Mapping[str, object], **endpoints: Sequence[str]) -> zenoh.Session:
        """Open a peer (see :func:`config`)."""
        session = zenoh.open(config(settings, **endpoints))
        self.sessions.append(session)
        return session

    def close(self) -> None:
        """Close every session."""
        for sub in self.subscribers:
            sub.undeclare()
        for s in reversed(self.sessions):
            s.close()
        self.subscribers.clear()
        self.sessions.clear()

    def subscribe(self, session: zenoh.Session, key: str) -> queue.Queue[bytes]:
        """The queue of the payloads a new subscriber of ``session`` on ``key`` gets."""
        got: queue.Queue[bytes] = queue.Queue()
        self.subscribers.append(
            session.declare_subscriber(key, lambda s: got.put(s.payload.to_bytes())))
        return got

    @staticmethod
    def free_port() -> int:
        """A TCP port free on 127.0.0.1 now."""
        with socket.socket() as s:
            s.bind(('127.0.0.1', 0))
            return int(s.getsockname()[1])

    @staticmethod
    def put_until_received(put: Callable[[], None], got: queue.Queue[bytes],
                           wait: float) -> bytes | None:
        """Put again and again until a payload arrives in ``got``; it, or None after ``wait``.

        A subscription takes a moment to reach the publisher, so one put may go nowhere.
        """
        end = time.monotonic() + wait
        while True:
            put()
            left = end - time.monotonic()
            if left <= 0:
                return None
            try:
                return got.get(timeout=min(0.05, left))
            except queue.Empty:
                pass

    def collect(self, session: zenoh.Session, key: str) -> list[bytes]:
        """The list (growing) of the payloads a new subscriber of ``session`` on ``key`` gets."""
        got: list[bytes] = []
        self.subscribers.append(
            session.declare_subscriber(key, lambda s: got.append(s.payload.to_bytes())))
        return got

    @staticmethod
    def repeat(act: Callable[[], None], wait: float,
               until: Callable[[], bool] = lambda: False) -> bool:
        """Call ``act`` every 50 ms until ``until()`` holds (True) or ``wait`` s pass (False)."""
        end = time.monotonic() + wait
        while True:
            act()
            if until():
                return True
            left = end - time.monotonic()
            if left <= 0:
                return False
            time.sleep(min(0.05, left))

    @staticmethod
    def connected(session: zenoh.Session, wait: float, count: int = 1) -> bool:
        """Whether ``session`` has ``count`` peers (at least) within ``wait`` seconds."""
        end = time.monotonic() + wait
        while len(list(session.info.peers_zid())) < count:
            if time.monotonic() > end:
                return False
            time.sleep(0.01)
        return True


class RecordingProxy:
    """A plain TCP forwarder on 127.0.0.1 that records every byte it forwards, both ways.

    What an eavesdropper on the path between two peers sees: runs an asyncio loop in a
    thread of its own; connect to :attr:`port`, it forwards to ``target_port``.
    """

    def __init__(self, target_port: int) -> None:
        self._target = target_port
        self._data = bytearray()
        self._tasks: set[asyncio.Task[None]] = set()
        self._loop = asyncio.new_event_loop()
        self._thread = threading.Thread(target=self._loop.run_forever, daemon=True)
        self._thread.start()
        self._server = asyncio.run_coroutine_threadsafe(
            asyncio.start_server(self._handle, '127.0.0.1', 0), self._loop).result(5)
        self.port = int(self._server.sockets[0].getsockname()[1])

    async def _handle(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        task = asyncio.current_task()
        assert task is not None
        self._tasks.add(task)
        try:
            up_reader, up_writer = await asyncio.open_connection('127.0.0.1', self._target)
        except OSError:
            writer.close()
            return
        await asyncio.gather(self._pipe(reader, up_writer), self._pipe(up_reader, writer))

    async def _pipe(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        try:
            while data := await reader.read(65536):
                self._data += data
                writer.write(data)
                await writer.drain()
        except (ConnectionError, asyncio.CancelledError):
            pass
        finally:
            writer.close()

    def recorded(self) -> bytes:
        """Every byte forwarded so far, both directions."""

        async def copy() -> bytes:
            return bytes(self._data)

        return asyncio.run_coroutine_threadsafe(copy(), self._loop).result(5)

    def close(self) -> None:
        """Stop forwarding and the thread."""

        async def shutdown() -> None:
            self._server.close()
            for t in self._tasks:
                t.cancel()
            await asyncio.gather(*self._tasks, return_exceptions=True)

        asyncio.run_coroutine_threadsafe(shutdown(), self._loop).result(5)
        self._loop.call_soon_threadsafe(self._loop.stop)
        self._thread.join(5)
        self._loop.close()


# The ends of each deployment of ``tls_certs``, by role.
TLS_SITES, TLS_NCS, TLS_ROUTER = ('site-alpha', 'site-beta'), ('nc-omega', 'intruder'), 'router-x'
DEPLOYMENTS = ('main', 'other')


@pytest.fixture(scope='module')
def tls_certs(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A directory with the deployments ``main`` and ``other`` (see the module's docstring)."""
    root = tmp_path_factory.mktemp('tls')
    for name in DEPLOYMENTS:
        certs.write_deployment(root / name, certs.make_deployment(
            TLS_SITES, TLS_NCS, router=TLS_ROUTER, hosts=['localhost', '127.0.0.1']))
    return root


@pytest.fixture
def peers() -> Iterator[Peers]:
    """:class:`Peers` of this test, closed at its end."""
    p = Peers()
    try:
        yield p
    finally:
        p.close()


@pytest.fixture
def eavesdropper() -> Iterator[Callable[[int], RecordingProxy]]:
    """A factory of :class:`RecordingProxy` (to a port), closed at the test's end."""
    made: list[RecordingProxy] = []

    def make(target_port: int) -> RecordingProxy:
        made.append(RecordingProxy(target_port))
        return made[-1]

    try:
        yield make
    finally:
        for proxy in made:
            proxy.close()
