"""``ispace console``'s own options: bad values end it with status 2 before any loop starts."""

from __future__ import annotations

import argparse
import socket
import subprocess
import sys
from pathlib import Path

import pytest
from ispace_console.cli import add_command, shown_host

pytestmark = pytest.mark.host


def console(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    """(exit status, stderr) of ``ispace console ARGV`` run in this process."""
    parser = argparse.ArgumentParser(prog='ispace')
    add_command(parser.add_subparsers())
    args = parser.parse_args(['console', *argv])
    return args.func(args), capsys.readouterr().err


@pytest.mark.parametrize(('argv', 'words'), [
    (['--token', ''], '--token must not be empty'),
    (['--token', '', '--host', '0.0.0.0'], '--token must not be empty'),
    (['--allowed-host', 'a b'], 'is not a host name'),
    (['--allowed-host', 'ok.lan', '--allowed-host', 'x:70000'], "'x:70000'"),
    (['--allowed-host', 'http://x'], 'is not a host name'),
    (['--port', '70000'], '--port must be in'),
])
def test_bad_console_options_exit_2_with_a_message(argv: list[str], words: str,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    code, err = console(argv, capsys)
    assert code == 2 and words in err and err.startswith('error: '), err


def test_the_command_line_refuses_an_empty_token_with_status_2() -> None:
    ispace = str(Path(sys.executable).parent / 'ispace')  # the console script of the venv
    done = subprocess.run([ispace, 'console', '--token', '', '--host', '0.0.0.0'],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 2 and '--token must not be empty' in done.stderr, done.stderr


def test_the_printed_url_names_the_machine_for_every_interface() -> None:
    assert shown_host('0.0.0.0') == shown_host('::') == shown_host('') == socket.gethostname()
    assert shown_host('127.0.0.1') == '127.0.0.1' and shown_host('10.1.2.3') == '10.1.2.3'
