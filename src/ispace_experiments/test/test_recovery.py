"""Where the recovery experiment shoves a UGV, and how it sees a shove (Fig. 17)."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from ispace_experiments.recovery import (
    GAP,
    LEAD,
    SPACING,
    path_length,
    shove_places,
    shoved_world,
    shoves_seen,
)
from ispace_sim.world import Obstacle, Shove, load_world


def _world_with_disc(center: tuple[float, float], radius: float):
    world = load_world('empty')
    disc = Obstacle('circle', (0, 0, 255), center=center, radius=radius)
    return dataclasses.replace(world, obstacles=(disc,))


def _line(y: float) -> np.ndarray:
    x = np.linspace(0.3, 3.7, 341)  # 1 cm apart, along +x
    return np.stack([x, np.full_like(x, y)], axis=1)


@pytest.mark.parametrize(('disc_y', 'side'), [(1.9, 1.0), (1.1, -1.0)])
def test_the_shove_is_before_the_closest_pass_and_toward_the_obstacle(disc_y, side):
    world = _world_with_disc((2.0, disc_y), 0.2)  # the path passes 0.2 m from its rim
    places = shove_places(_line(1.5), world, size=0.08)
    assert len(places) == 1  # one obstacle, one pass (the next is < SPACING away)
    (x, y), left = places[0]['at'], places[0]['left']
    assert x == pytest.approx(2.0 - LEAD, abs=0.011) and y == pytest.approx(1.5)
    assert left == pytest.approx(side * 0.08)  # +y is the path's left
    (away,) = shove_places(_line(1.5), world, size=0.3, toward=False)  # away: not capped
    assert away['at'] == places[0]['at'] and away['left'] == pytest.approx(-side * 0.3)


def test_a_shove_never_brings_the_body_within_the_gap_of_the_obstacle():
    world = _world_with_disc((2.0, 1.9), 0.2)
    radius = world.robots[0].body_radius
    (place,) = shove_places(_line(1.5), world, size=0.5)
    x, y = place['at']
    room = math.hypot(x - 2.0, y - 1.9) - 0.2 - radius - GAP
    assert place['left'] == pytest.approx(room, abs=1e-3)
    # a pass with less room than MIN_SHOVE (2.2 cm here) is not shoved at all
    tight = shove_places(_line(1.5), _world_with_disc((2.0, 1.72), 0.2), size=0.5)
    assert all(abs(p['at'][0] - (2.0 - LEAD)) > 0.05 for p in tight), tight


def test_several_obstacles_give_their_passes_in_path_order_spaced_apart():
    discs = tuple(Obstacle('circle', (0, 0, 255), center=(cx, 1.9), radius=0.2)
                  for cx in (1.2, 2.2, 3.2))
    world = dataclasses.replace(load_world('empty'), obstacles=discs)
    path = _line(1.5)
    places = shove_places(path, world, size=0.05)
    xs = [p['at'][0] for p in places]
    assert xs == sorted(xs) and len(xs) == 3
    assert np.allclose(xs, [1.2 - LEAD, 2.2 - LEAD, 3.2 - LEAD], atol=0.011)
    assert min(np.diff(xs)) >= SPACING
    assert shove_places(path[:2], world, size=0.05) == []  # no path, no place


def test_a_shoved_world_is_the_packaged_one_with_its_first_robot_s_shoves(tmp_path: Path):
    file = shoved_world('default', [{'at': [1.0, 0.5], 'left': -0.1}], tmp_path)
    world, packaged = load_world(file), load_world('default')
    assert world.robots[0].shoves == (Shove((1.0, 0.5), -0.1),)
    assert [o.center for o in world.obstacles] == [o.center for o in packaged.obstacles]
    assert world.robots[0].start == packaged.robots[0].start


def test_shoves_are_the_trajectory_s_jumps():
    x = np.linspace(0.0, 1.0, 201)  # 5 mm a sample
    y = np.zeros_like(x)
    y[80:] += 0.1  # one shove of 10 cm
    assert shoves_seen({'x': x, 'y': y}) == 1
    assert shoves_seen({'x': x, 'y': np.zeros_like(x)}) == 0
    assert path_length(np.stack([x, y], axis=1))[-1] == pytest.approx(
        1.0 - 0.005 + math.hypot(0.005, 0.1))
