"""``ispace foxglove``: serves the loop until SIGINT; bad options are refused at once."""

from __future__ import annotations

import os
import re
import selectors
import signal
import subprocess
import sys
import time

import pytest
from ispace_foxglove.cli import run

pytestmark = pytest.mark.host

ISPACE = os.path.join(os.path.dirname(sys.executable), 'ispace')
WAIT = 30.0  # [s] for the loop to build and the server to listen, on a busy machine


def test_the_command_serves_the_loop_and_stops_on_sigint(foxglove_client, raw_handshake):
    proc = subprocess.Popen([ISPACE, 'foxglove', '--port', '0', '--camera-rate', '2',
                             '--allow-origin', 'https://app.foxglove.dev/'],
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        sel = selectors.DefaultSelector()
        sel.register(proc.stdout, selectors.EVENT_READ)
        deadline = time.monotonic() + WAIT
        line = ''
        while 'ws://' not in line and time.monotonic() < deadline and proc.poll() is None:
            if sel.select(timeout=0.5):
                line = proc.stdout.readline()
        match = re.search(r'ws://127\.0\.0\.1:(\d+)', line)
        assert match, f'no server line: {line!r} (exit {proc.poll()})'
        port = int(match.group(1))
        client = foxglove_client(port, origin='https://app.foxglove.dev')  # the web app
        assert client.wait(lambda: client.channel('/ugv0/edge_map') is not None, WAIT)
        assert client.server_info['name'] == 'ispace default'
        assert raw_handshake(port, origin='https://evil.example')[0] == 403
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=WAIT) == 128 + signal.SIGINT
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


@pytest.mark.parametrize('argv', [['--port', '-1'], ['--port', '65536']])
def test_a_bad_port_is_refused(argv, capsys):
    from ispace_bringup.cli import build_parser

    args = build_parser().parse_args(['foxglove', *argv])
    assert run(args) == 2
    assert '--port must be in [0, 65535]' in capsys.readouterr().err


@pytest.mark.parametrize('origin', ['null', 'app.foxglove.dev', 'https://a.dev/path'])
def test_a_bad_allowed_origin_is_refused(origin, capsys):
    from ispace_bringup.cli import build_parser

    args = build_parser().parse_args(['foxglove', '--allow-origin', origin])
    assert run(args) == 2
    assert '--allow-origin' in capsys.readouterr().err


def test_a_taken_port_is_refused_and_the_loop_closed(capsys):
    import socket

    from ispace_bringup.cli import build_parser

    with socket.socket() as taken:
        taken.bind(('127.0.0.1', 0))
        taken.listen()
        args = build_parser().parse_args(['foxglove', '--port', str(taken.getsockname()[1])])
        assert args.func(args) == 2
    assert 'cannot serve Foxglove on 127.0.0.1' in capsys.readouterr().err
