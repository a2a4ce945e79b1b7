"""Host, Origin and token checks: the rules alone, then through a real server on loopback.

The server is fed by hand (no ROS): a foreign ``Origin`` gets no WebSocket (403 before it
opens: no hello, and nothing it could send reaches the loop), a foreign ``Host`` gets 403
on the page, an asset and ``/ws``; the console's own names and ``--allowed-host`` ones are
served; a wrong token of any text is 403, never 500.
"""

from __future__ import annotations

import asyncio
import json
import urllib.error
import urllib.request
from collections.abc import Iterator
from typing import Any

import aiohttp
import pytest
from ispace_console.access import Access
from ispace_console.hosts import bound_names, normal_name, parse_allowed, split_host
from ispace_console.hub import Hub, Requests
from ispace_console.server import ConsoleServer, ServerThread, page_url

TIMEOUT = 10.0  # [s] bound on each request of these tests


def test_host_values_split_into_a_normal_name_and_a_port() -> None:
    assert split_host('LocalHost.:8080') == ('localhost', 8080)
    assert split_host('127.0.0.1') == ('127.0.0.1', None)
    assert split_host('[::1]:80') == ('::1', 80)
    assert split_host('[0:0::1]') == ('::1', None)
    assert split_host('[::ffff:127.0.0.1]:9') == ('127.0.0.1', 9)
    for bad in ('', ':80', '::1', '[::1', '[::1]x', '[evil]:1', 'a:b', 'a:99999', 'a b:1',
                'evil.example/x', 'user@host:1', 'host:+80', 'h\u00e9:1', 'a..b'):
        assert split_host(bad) is None, bad
    assert normal_name('[::1]') == '::1' and normal_name('Vm.') == 'vm'


def test_a_loopback_bind_answers_to_localhost_and_its_addresses_only() -> None:
    for host in ('127.0.0.1', 'localhost', '::1'):
        assert {'localhost', '127.0.0.1', '::1'} <= bound_names(host, timeout=2.0)
    assert 'vm.example' not in bound_names('127.0.0.1', timeout=2.0)
    assert bound_names('10.1.2.3', timeout=2.0) >= {'10.1.2.3'}
    assert 'localhost' not in bound_names('10.1.2.3', timeout=2.0)


def test_the_rules_for_host_and_origin() -> None:
    local = ('127.0.0.1', 8080)
    access = Access.bound_to('127.0.0.1', allowed=[('console.lan', None), ('tunnel', 9000)])
    for ok in ('localhost:8080', '127.0.0.1:8080', '[::1]:8080', 'console.lan:8080',
               'tunnel:9000', 'LOCALHOST.:8080'):
        assert access.host_refusal([ok], local) is None, ok
    for bad in ('evil.example:8080', 'localhost:8081', 'localhost', 'tunnel:8080',
                'console.lan:9000', '127.0.0.1:8080.evil.example', ''):
        assert access.host_refusal([bad], local), bad
    assert access.host_refusal([], local) and access.host_refusal(['a:1', 'a:1'], local)
    assert access.host_refusal(['localhost:8080'], None)  # the connection is gone
    for ok in ('http://localhost:8080', 'http://127.0.0.1:8080', 'HTTP://[::1]:8080',
               'http://tunnel:9000'):
        assert access.origin_refusal([ok], local) is None, ok
    for bad in ('http://evil.example', 'http://evil.example:8080', 'https://127.0.0.1:8080',
                'http://127.0.0.1:8081', 'null', 'file://', 'http://127.0.0.1:8080/x',
                'http://user@127.0.0.1:8080', 'ws://127.0.0.1:8080'):
        assert access.origin_refusal([bad], local), bad
    # no Origin (a native client): on loopback, or with the token (checked before)
    assert access.origin_refusal([], local) is None
    off = Access.bound_to('10.1.2.3')
    assert off.origin_refusal([], ('10.1.2.3', 8080))
    assert Access.bound_to('10.1.2.3', token='t').origin_refusal([], ('10.1.2.3', 8080)) is None
    with pytest.raises(ValueError):
        Access.bound_to('127.0.0.1', token='')


def test_every_interface_answers_to_the_address_a_request_came_in_at() -> None:
    access = Access.bound_to('0.0.0.0', timeout=2.0)
    local = ('10.9.8.7', 8080)
    assert access.host_refusal(['10.9.8.7:8080'], local) is None
    assert access.host_refusal(['localhost:8080'], local) is None
    assert access.origin_refusal(['http://10.9.8.7:8080'], local) is None
    assert access.host_refusal(['10.9.8.6:8080'], local)
    assert access.host_refusal(['evil.example:8080'], local)


def test_tokens_are_compared_as_utf8_bytes() -> None:
    access = Access.bound_to('127.0.0.1', token='s3cret')
    for wrong in ('\u00e9', '\udcff', '', 's3cre', 's3cret\x00', None):
        assert access.token_ok(wrong) is False, wrong
    assert access.token_ok('s3cret')
    assert Access.bound_to('127.0.0.1', token='\u00e9t\u00e9').token_ok('\u00e9t\u00e9')
    assert Access.bound_to('127.0.0.1').token_ok(None)


def test_allowed_host_values() -> None:
    assert parse_allowed('Console.Lan') == ('console.lan', None)
    assert parse_allowed('localhost:9000') == ('localhost', 9000)
    assert parse_allowed('[fe80::1]') == ('fe80::1', None)
    for bad in ('', '*', 'a b', 'http://x', 'x:', 'x:70000', 'fe80::1'):
        with pytest.raises(ValueError):
            parse_allowed(bad)


def test_the_page_url_brackets_ipv6_and_quotes_the_token() -> None:
    assert page_url('127.0.0.1', 80, None) == 'http://127.0.0.1:80/'
    assert page_url('::1', 8080, 'a b&\u00e9') == 'http://[::1]:8080/?token=a%20b%26%C3%A9'


@pytest.fixture
def served() -> Iterator[tuple[ServerThread, Requests, ConsoleServer]]:
    """A console on 127.0.0.1 that also answers to ``console.lan`` (as --allowed-host)."""
    hub, requests = Hub(), Requests()
    server = ConsoleServer(hub, requests, robots=['ugv0'], mode='attach', world=None,
                           limits={}, allowed_hosts=[('console.lan', None)])
    thread = ServerThread(server.app())
    try:
        yield thread, requests, server
    finally:
        thread.close()


def status(url: str, host: str | None = None) -> int:
    """The HTTP status of GET ``url`` (with ``Host: host`` when given)."""
    req = urllib.request.Request(url, headers={'Host': host} if host else {})
    try:
        with urllib.request.urlopen(req, timeout=TIMEOUT) as reply:
            return int(reply.status)
    except urllib.error.HTTPError as exc:
        body = exc.read().decode()
        assert exc.code != 403 or body, 'a refusal says why'
        return int(exc.code)


async def ws_hello(url: str, **kw: Any) -> dict[str, Any]:
    """Open ``url`` (aiohttp's ``ws_connect`` options ``kw``); the first message."""
    async with aiohttp.ClientSession() as s, s.ws_connect(url, **kw) as ws:
        return dict(json.loads((await ws.receive(timeout=TIMEOUT)).data))


async def ws_refused(url: str, **kw: Any) -> int:
    """The HTTP status that refused the WebSocket at ``url`` (fails if it opened)."""
    async with aiohttp.ClientSession() as s:
        with pytest.raises(aiohttp.WSServerHandshakeError) as err:
            async with s.ws_connect(url, **kw) as ws:
                await ws.send_str(json.dumps({'type': 'stop', 'hold': True}))
        return int(err.value.status)


def test_a_foreign_origin_gets_no_websocket_and_reaches_nothing(served: Any) -> None:
    thread, requests, server = served
    port = thread.port
    url = f'http://127.0.0.1:{port}/ws'
    for origin in ('http://evil.example', f'http://127.0.0.1:{port}.evil.example',
                   f'http://127.0.0.1:{port + 1}', 'null', f'https://127.0.0.1:{port}'):
        assert asyncio.run(ws_refused(url, origin=origin)) == 403, origin
    assert requests.drain() == [] and not server.sockets
    # the page's own origin, at each of the console's names, and a native client without one
    for origin in (f'http://127.0.0.1:{port}', f'http://localhost:{port}',
                   f'http://console.lan:{port}', None):
        hello = asyncio.run(ws_hello(url, origin=origin))
        assert hello['type'] == 'hello', origin


def test_a_foreign_host_is_refused_on_the_page_an_asset_and_the_websocket(served: Any) -> None:
    thread, _, _ = served
    port = thread.port
    base = f'http://127.0.0.1:{port}'
    for path in ('/', '/static/console.js', '/static/index.html', '/nothing-here'):
        assert status(base + path, f'evil.example:{port}') == 403, path
        assert status(base + path, f'localhost:{port + 1}') == 403, path
    assert asyncio.run(ws_refused(f'{base}/ws', headers={'Host': f'evil.example:{port}'})) == 403
    # both loopback names with the port, and the allowed name
    for host in (f'localhost:{port}', f'127.0.0.1:{port}', f'console.lan:{port}', None):
        assert status(base + '/', host) == 200, host
        assert status(base + '/static/console.js', host) == 200, host
    assert status(base + '/nothing-here') == 404
    hello = asyncio.run(ws_hello(f'{base}/ws', headers={'Host': f'console.lan:{port}'},
                                 origin=f'http://console.lan:{port}'))
    assert hello['type'] == 'hello'


def test_a_wrong_token_of_any_text_is_403_never_500() -> None:
    server = ConsoleServer(Hub(), Requests(), robots=['ugv0'], mode='attach', world=None,
                           limits={}, token='\u00e9t\u00e9 &')
    thread = ServerThread(server.app(), token='\u00e9t\u00e9 &')
    try:
        base = f'http://127.0.0.1:{thread.port}'
        for query in ('?token=%C3%A9', '?token=%FF%FE', '?token=%ED%B3%BF', '?token=',
                      '?token=%C3%A9t%C3%A9', '?token=%00', ''):
            assert status(f'{base}/{query}') == 403, query
            assert status(f'{base}/ws{query}') == 403, query
        assert status(thread.url) == 200  # the URL it gives: the token quoted
        hello = asyncio.run(ws_hello(f'{base}/ws?token=%C3%A9t%C3%A9%20%26'))
        assert hello['type'] == 'hello'
    finally:
        thread.close()
