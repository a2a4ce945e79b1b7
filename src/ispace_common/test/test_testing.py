"""The test helpers themselves: a stall monitor that sees a process-wide stop."""

from __future__ import annotations

import random
import time

from ispace_common.testing import StallMonitor


def test_a_call_that_keeps_the_gil_is_recorded_as_a_stall() -> None:
    data = [random.random() for _ in range(1_500_000)]
    with StallMonitor() as monitor:
        time.sleep(0.02)  # the monitor thread is running
        start = time.time_ns()
        data.sort()  # one C call that never gives up the GIL: every thread stops
        end = time.time_ns()
        time.sleep(0.02)
    assert end - start > 50_000_000, 'the sort was too quick to be a stall here'
    covered = sum(min(b, end) - max(a, start) for a, b in monitor.stalls if a < end and b > start)
    assert covered > 0.8 * (end - start), (monitor.stalls, start, end)
    assert monitor.overlaps(start, end)
    assert not monitor.overlaps(end + 10_000_000_000, end + 20_000_000_000)
