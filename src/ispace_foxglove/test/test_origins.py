"""The handshake policy: no Origin, loopback origins and allowed ones; the bound Host only."""

from __future__ import annotations

import pytest
from ispace_foxglove.origins import HandshakePolicy, host_names, normalise_origin


@pytest.mark.parametrize(('origin', 'normal'), [
    ('https://app.foxglove.dev', 'https://app.foxglove.dev'),
    ('HTTPS://App.Foxglove.dev/', 'https://app.foxglove.dev'),
    ('https://app.foxglove.dev:443', 'https://app.foxglove.dev'),
    ('http://robot.lan:8080', 'http://robot.lan:8080'),
    ('http://[::1]:80', 'http://[::1]'),
    ('http://[0:0::1]', 'http://[0:0::1]'),
])
def test_origins_are_normalised(origin, normal):
    assert normalise_origin(origin) == normal


@pytest.mark.parametrize('origin', [
    'null', 'file://', 'app.foxglove.dev', 'https://', 'https://a.dev/path', 'https://a.dev?x',
    'https://user@a.dev', 'https://a.dev:99999', 'https://a.dev:x', 'https://[zz]', '://a.dev',
    'https://a dev', '*',
])
def test_what_is_not_an_origin(origin):
    with pytest.raises(ValueError):
        normalise_origin(origin)


def test_host_names_of_binds():
    assert host_names('127.0.0.1', 8765) == {'localhost:8765', '127.0.0.1:8765',
                                             '[::1]:8765'}
    assert host_names('localhost', 80) == {'localhost:80', '127.0.0.1:80', '[::1]:80',
                                           'localhost', '127.0.0.1', '[::1]'}
    assert host_names('::1', 1) == host_names('[::1]', 1) == host_names('127.0.0.2', 1)
    assert host_names('0.0.0.0', 5) is None and host_names('::', 5) is None
    assert host_names('192.168.1.5', 9) == {'192.168.1.5:9'}
    assert host_names('Robot.lan', 9) == {'robot.lan:9'}
    assert host_names('fe80::0:1', 9) == {'[fe80::1]:9'}


def test_the_policy():
    policy = HandshakePolicy.of('127.0.0.1', 8765, ['https://app.foxglove.dev/'])
    host = ['127.0.0.1:8765']
    for origin in ([], ['http://localhost'], ['https://127.0.0.1:3000'], ['http://[::1]:1'],
                   ['https://app.foxglove.dev'], ['https://APP.foxglove.dev:443/']):
        assert policy.refusal(origin, host) is None, origin
    for origin in (['http://evil.example'], ['null'], ['ws://localhost'],
                   ['http://localhost.evil.example'], ['https://app.foxglove.dev:1'],
                   ['http://localhost', 'http://localhost']):
        assert policy.refusal(origin, host)[0] == 'origin', origin
    for hosts in ([], ['evil.example:8765'], ['127.0.0.1:8766'], host * 2, ['localhost']):
        assert policy.refusal([], hosts)[0] == 'host', hosts
    anywhere = HandshakePolicy.of('0.0.0.0', 8765)
    assert anywhere.refusal([], ['evil.example:8765']) is None
    assert anywhere.refusal(['http://evil.example'], ['x:1'])[0] == 'origin'
    with pytest.raises(ValueError, match='not an origin'):
        HandshakePolicy.of('127.0.0.1', 1, ['app.foxglove.dev'])
