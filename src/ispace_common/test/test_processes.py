"""Child processes stop on the signal, and one that ignores it is killed after the timeout."""

from __future__ import annotations

import signal
import subprocess
import sys

import pytest
from ispace_common.processes import stop_processes

pytestmark = pytest.mark.host

POLITE = 'import time\nwhile True: time.sleep(0.01)'
STUBBORN = ('import signal, sys, time\nsignal.signal(signal.SIGTERM, signal.SIG_IGN)\n'
            'print("ready", flush=True)\nwhile True: time.sleep(0.01)')


def test_stops_on_the_signal_and_kills_what_ignores_it() -> None:
    polite = subprocess.Popen([sys.executable, '-c', POLITE])
    stubborn = subprocess.Popen([sys.executable, '-c', STUBBORN], stdout=subprocess.PIPE)
    assert stubborn.stdout is not None and stubborn.stdout.readline() == b'ready\n'
    stop_processes([polite, stubborn], sig=signal.SIGTERM, timeout=2.0)
    assert polite.returncode == -signal.SIGTERM
    assert stubborn.returncode == -signal.SIGKILL
    done = subprocess.Popen([sys.executable, '-c', 'pass'])
    done.wait()
    stop_processes([done])  # an ended process is left alone
    assert done.returncode == 0
