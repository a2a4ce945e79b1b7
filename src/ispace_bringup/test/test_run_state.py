"""A run's end conditions from its state alone (no loop is spun); its compact logs."""

from __future__ import annotations

import pytest
from ispace_bringup.config import RunConfig
from ispace_bringup.run_state import (
    RunState,
    Sample,
    SampleLog,
    StampTimes,
    TickTimes,
    finished,
)

CONFIG = RunConfig(goal_tolerance=0.10, unreachable_hold=3.0, time_limit=60.0)


def _state(*positions: tuple[float, float]) -> RunState:
    state = RunState(goal=(2.0, 1.0), start=(0.5, 0.5), resolution=0.0125)
    for k, (x, y) in enumerate(positions):
        state.samples.append(Sample(0.1 * k, x, y, 0.0, None, (0.0, 0.0)))
    return state


def test_a_run_without_news_goes_on_until_its_time_limit() -> None:
    state = _state()
    assert finished(state, CONFIG, now=0.0) is None
    assert finished(state, CONFIG, now=59.99) is None
    assert finished(state, CONFIG, now=60.0) == 'time_limit'


def test_arrival_is_the_newest_sample_within_the_tolerance() -> None:
    assert finished(_state((0.5, 0.5), (1.85, 1.0)), CONFIG, now=5.0) is None
    assert finished(_state((0.5, 0.5), (1.95, 1.05)), CONFIG, now=5.0) == 'arrived'
    # passing through the goal earlier does not count: the newest sample decides
    assert finished(_state((2.0, 1.0), (1.5, 1.0)), CONFIG, now=5.0) is None
    # arrival wins over a time limit reached at the same step
    assert finished(_state((2.0, 1.0)), CONFIG, now=60.0) == 'arrived'


def test_unreachable_ends_the_run_only_once_held_for_unreachable_hold() -> None:
    state = _state((0.5, 0.5))
    state.unreachable_since = 10.0
    assert finished(state, CONFIG, now=10.0) is None
    assert finished(state, CONFIG, now=12.99) is None
    assert finished(state, CONFIG, now=13.0) == 'unreachable'
    state.unreachable_since = None  # the planner found a way again
    assert finished(state, CONFIG, now=13.0) is None


def test_the_sample_log_reads_back_what_was_appended() -> None:
    log = SampleLog()
    assert len(log) == 0 and not log and log.table().shape == (0, 9)
    a = Sample(0.1, 1.0, 2.0, 0.5, None, (0.3, -0.2))
    b = Sample(0.2, 1.1, 2.1, 0.6, (1.0, 2.0, 0.4), (0.0, 0.0))
    log.append(a)
    log.append(b)
    assert len(log) == 2 and log[0] == a and log[-1] == b and list(log) == [a, b]
    assert log[0:2] == [a, b]
    assert log.table()[:, 1:3].tolist() == [[1.0, 2.0], [1.1, 2.1]]
    with pytest.raises(IndexError):
        log[2]


def test_stamp_times_keep_the_first_arrival_of_each_stamp() -> None:
    times = StampTimes()
    times.add(5, 1.0, 10.0)
    times.add(7, 1.1, 10.1)
    times.add(5, 1.2, 10.2)  # a copy: not added again
    for k in range(StampTimes.RECENT + 10):  # 5 drops out of the recent ones
        times.add(100 + k, 2.0, 20.0)
    times.add(5, 9.0, 90.0)  # a late copy: kept, yet the first arrival still counts
    assert times[5] == (1.0, 10.0) and times[7] == (1.1, 10.1)
    assert 5 in times and 6 not in times
    assert len(times) == 2 + StampTimes.RECENT + 10
    assert dict(times.items())[7] == (1.1, 10.1)


def test_tick_times_are_a_mapping_whose_newest_note_wins() -> None:
    ticks = TickTimes()
    for k in range(1000):
        ticks[k * 10_000_000] = k * 0.001
    ticks[20_000_000] = 5.0  # noted again at the same tick (a clock reset): the newest wins
    assert len(ticks) == 1000 and ticks[20_000_000] == 5.0 and ticks[990_000_000] == 0.099
    assert 10_000_000 in ticks and 15_000_000 not in ticks
    with pytest.raises(KeyError):
        ticks[15_000_000]
