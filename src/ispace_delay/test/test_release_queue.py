"""ReleaseQueue without ROS: release order, ties, due times, the epoch and clock resets."""

from __future__ import annotations

import random

import pytest
from ispace_delay.release_queue import ReleaseQueue


def test_due_returns_copies_in_release_order_and_keeps_the_rest() -> None:
    q: ReleaseQueue[str] = ReleaseQueue()
    for release, name in [(300, 'c'), (100, 'a'), (500, 'e'), (200, 'b'), (400, 'd')]:
        q.push(release, name)
    assert len(q) == 5 and q.next_release() == 100
    assert q.due(250) == [(100, 'a'), (200, 'b')]
    assert len(q) == 3 and q.next_release() == 300
    assert q.due(250) == []
    assert q.due(10_000) == [(300, 'c'), (400, 'd'), (500, 'e')]
    assert len(q) == 0 and q.next_release() is None


def test_ties_leave_in_push_order() -> None:
    q: ReleaseQueue[int] = ReleaseQueue()
    for i in range(10):
        q.push(1000 if i % 2 else 2000, i)
    assert [p for _, p in q.due(1000)] == [1, 3, 5, 7, 9]
    assert [p for _, p in q.due(2000)] == [0, 2, 4, 6, 8]


def test_a_copy_is_due_at_exactly_its_release_time_not_a_nanosecond_before() -> None:
    q: ReleaseQueue[str] = ReleaseQueue()
    q.push(1_000_000_000, 'x')
    assert q.due(999_999_999) == []
    assert q.due(1_000_000_000) == [(1_000_000_000, 'x')]


def test_payloads_are_handed_back_as_pushed() -> None:
    q: ReleaseQueue[tuple[bytes, int]] = ReleaseQueue()
    payload = (b'\x00\x01cdr', 42)
    q.push(7, payload)
    [(release, out)] = q.due(7)
    assert release == 7 and out is payload


def test_matches_a_sorted_reference_on_random_pushes_and_polls() -> None:
    rng = random.Random(3)
    q: ReleaseQueue[int] = ReleaseQueue()
    reference: list[tuple[int, int]] = []  # (release, push index)
    released: list[tuple[int, int]] = []
    now = 0
    for i in range(2000):
        release = now + rng.choice([0, 0, 1, 5, 50, 500])  # many ties
        q.push(release, i)
        reference.append((release, i))
        if rng.random() < 0.3:
            now += rng.randrange(0, 100)
            released += q.due(now)
    released += q.due(now + 1000)
    assert released == sorted(reference)


def test_model_time_starts_the_epoch_and_release_ns_maps_back() -> None:
    q: ReleaseQueue[str] = ReleaseQueue()
    assert q.epoch_ns is None
    with pytest.raises(RuntimeError, match='epoch'):
        q.release_ns(0.1)
    assert q.model_time(5_000_000_000) == 0.0
    assert q.epoch_ns == 5_000_000_000
    assert q.model_time(5_250_000_000) == pytest.approx(0.25, abs=1e-12)
    assert q.epoch_ns == 5_000_000_000  # a later reading does not move the epoch
    assert q.release_ns(0.25) == 5_250_000_000
    assert q.release_ns(1e-9) == 5_000_000_001  # rounded to the nanosecond


def test_the_clock_going_forward_or_standing_still_changes_nothing() -> None:
    q: ReleaseQueue[str] = ReleaseQueue()
    assert q.observe(100) is None  # the first reading
    q.model_time(100)
    q.push(500, 'a')
    assert q.observe(100) is None and q.observe(300) is None
    assert len(q) == 1 and q.epoch_ns == 100 and q.resets == 0


def test_the_clock_going_backwards_discards_the_queue_and_restarts_the_epoch() -> None:
    q: ReleaseQueue[str] = ReleaseQueue()
    q.observe(10_000)
    q.model_time(10_000)
    for release in (12_000, 11_000, 13_000):
        q.push(release, 'stale')
    assert q.observe(2_000) == 3  # a simulation restart
    assert len(q) == 0 and q.next_release() is None and q.due(10**12) == []
    assert q.epoch_ns is None and q.resets == 1
    assert q.model_time(2_000) == 0.0 and q.epoch_ns == 2_000  # the new epoch
    q.push(q.release_ns(0.5), 'fresh')
    assert q.due(2_000 + 500_000_000) == [(500_002_000, 'fresh')]
    assert q.observe(2_500) is None  # compared with the last reading, not the epoch


def test_a_reset_of_an_empty_queue_is_still_reported() -> None:
    """The relay restarts its link model on every reset, even with nothing queued."""
    q: ReleaseQueue[str] = ReleaseQueue()
    q.observe(50)
    q.model_time(50)
    assert q.observe(49) == 0
    assert q.epoch_ns is None and q.resets == 1


def test_reset_discards_and_counts() -> None:
    q: ReleaseQueue[int] = ReleaseQueue()
    q.model_time(0)
    q.push(1, 1)
    q.push(2, 2)
    assert q.reset() == 2 and q.reset() == 0
    assert q.resets == 2 and len(q) == 0 and q.epoch_ns is None
