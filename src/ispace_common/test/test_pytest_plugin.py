"""The shared pytest plugin: tests marked ``host`` run one at a time on one xdist worker."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

CASES = """
import pytest

pytestmark = pytest.mark.host


@pytest.mark.parametrize('i', range(6))
def test_host(i):
    pass


@pytest.mark.parametrize('i', range(6))
def test_free(i):
    pass
"""


def test_host_tests_share_one_worker(tmp_path: Path) -> None:
    pytest.importorskip('xdist', reason='make test runs under pytest-xdist; this one without')
    (tmp_path / 'test_cases.py').write_text(CASES.replace('def test_free', 'def test_other'))
    (tmp_path / 'test_free.py').write_text(CASES.replace('pytestmark = pytest.mark.host\n', ''))
    done = subprocess.run([sys.executable, '-m', 'pytest', '-n', '2', '--dist', 'loadgroup',
                           '-v', '-p', 'no:cacheprovider', str(tmp_path)],
                          capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert done.returncode == 0, done.stdout[-2000:]
    ran = re.findall(r'\[(gw\d)\] \[\s*\d+%\] PASSED (\S+)', done.stdout)
    host = {worker for worker, test in ran if 'test_cases.py' in test}
    assert len(ran) == 24 and len(host) == 1, done.stdout[-2000:]
    assert all(test.endswith('@host') for _, test in ran if 'test_cases.py' in test)
