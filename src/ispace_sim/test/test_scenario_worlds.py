"""The multi-robot scenario worlds: placements that can run, and exact antipodal symmetry."""

import itertools
import math
from dataclasses import replace

import cv2
import numpy as np
import pytest
from ispace_sim.world import (
    SCENARIO_NAMES,
    WORLD_NAMES,
    WORLDS_DIR,
    Obstacle,
    World,
    load_world,
)

MARGIN = 0.05  # [m] the least room between a body and a wall, an obstacle or another body


def _clearance(ob: Obstacle, p: tuple[float, float]) -> float:
    """Distance [m] from ``p`` to the obstacle's boundary, negative inside."""
    if ob.kind == 'circle':
        return math.dist(ob.center, p) - ob.radius
    contour = ob.vertices.astype(np.float32).reshape(-1, 1, 2)
    return -float(cv2.pointPolygonTest(contour, (float(p[0]), float(p[1])), True))


def _room(world: World, p: tuple[float, float]) -> float:
    """The least distance [m] from ``p`` to a wall or an obstacle."""
    walls = min(p[0], p[1], world.width - p[0], world.height - p[1])
    return min([walls, *(_clearance(ob, p) for ob in world.obstacles)])


def test_every_packaged_file_is_listed() -> None:
    files = {p.stem for p in WORLDS_DIR.glob('*.yaml')}
    assert files == set(WORLD_NAMES) | set(SCENARIO_NAMES)
    assert all(len(load_world(n).robots) == 1 for n in WORLD_NAMES)


@pytest.mark.parametrize('name', SCENARIO_NAMES)
def test_scenario_world_places_its_robots_with_room(name: str) -> None:
    world = load_world(name)
    n = len(world.robots)
    assert 2 <= n <= 5
    assert [r.id for r in world.robots] == [f'ugv{k}' for k in range(n)]
    assert [r.marker_id for r in world.robots] == list(range(n))
    # the default world's UGV, id, pose and goal aside
    ref = load_world('default').robots[0]
    for r in world.robots:
        assert replace(r, id=ref.id, marker_id=ref.marker_id, start=ref.start,
                       goal=ref.goal) == ref, r.id
        assert r.goal is not None
        assert _room(world, r.start[:2]) > r.body_radius + MARGIN, r.id
        assert _room(world, r.goal) > r.body_radius + MARGIN, r.id
    for a, b in itertools.combinations(world.robots, 2):
        assert math.dist(a.start[:2], b.start[:2]) > 2 * ref.body_radius + MARGIN
        assert a.goal is not None and b.goal is not None
        assert math.dist(a.goal, b.goal) > 2 * ref.body_radius + MARGIN


@pytest.mark.parametrize(('name', 'n'), [('antipodal2', 2), ('antipodal4', 4),
                                         ('antipodal5', 5)])
def test_antipodal_worlds_are_exactly_symmetric(name: str, n: int) -> None:
    world = load_world(name)
    centre = np.array([world.width / 2, world.height / 2])
    starts = np.array([r.start[:2] for r in world.robots])
    goals = np.array([r.goal for r in world.robots], dtype=float)
    assert len(starts) == n and world.obstacles == ()
    np.testing.assert_allclose(goals, 2 * centre - starts, atol=1e-6)
    radii = np.hypot(*(starts - centre).T)
    np.testing.assert_allclose(radii, radii[0], atol=1e-6)
    angles = np.sort(np.mod(np.arctan2(*(starts - centre).T[::-1]), 2 * np.pi))
    np.testing.assert_allclose(np.diff(angles), 2 * np.pi / n, atol=1e-5)
    for r, (sx, sy) in zip(world.robots, starts, strict=True):  # each faces the centre
        to_centre = math.atan2(centre[1] - sy, centre[0] - sx)
        assert abs(math.remainder(r.start[2] - to_centre, 2 * math.pi)) < 1e-5
