"""A run's end conditions, decided from its state alone (no loop is spun)."""

from __future__ import annotations

from ispace_bringup.config import RunConfig
from ispace_bringup.run_state import RunState, Sample, finished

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
