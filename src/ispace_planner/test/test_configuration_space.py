"""The configuration space: edges grown by the UGV's size, passages, its own footprint."""

from __future__ import annotations

import numpy as np
import pytest
from ispace_planner.configuration_space import configuration_space, free_disc, grow
from ispace_planner.harmonic import solve
from scipy import ndimage


def _brute_grow(occupied: np.ndarray, radius: float, walled: bool) -> np.ndarray:
    """Every cell within ``radius`` of an occupied cell (or of the outside), by brute force."""
    h, w = occupied.shape
    pad = np.ones((h + 2, w + 2), bool) if walled else np.zeros((h + 2, w + 2), bool)
    pad[1:-1, 1:-1] = occupied
    rows, cols = np.nonzero(pad)
    rr, cc = np.mgrid[0:h, 0:w]
    out = np.zeros((h, w), bool)
    for r, c in zip(rows - 1, cols - 1, strict=True):
        out |= (rr - r) ** 2 + (cc - c) ** 2 <= radius * radius
    return out


@pytest.mark.parametrize('seed', range(4))
def test_grow_is_the_set_of_cells_within_the_radius(seed: int) -> None:
    rng = np.random.default_rng(seed)
    occupied = rng.random((23, 31)) < 0.02
    for radius in (0.0, 0.5, 1.0, 2.5, 3.0, 4.2):
        for walled in (True, False):
            expected = occupied if radius < 1 else _brute_grow(occupied, radius, walled)
            assert np.array_equal(grow(occupied, radius, walled=walled), expected), (
                radius, walled)
    assert not grow(np.zeros((5, 6), bool), 3.0, walled=False).any()
    with pytest.raises(ValueError, match='radius'):
        grow(occupied, -1.0)


def _passage(width: int) -> tuple[np.ndarray, tuple[int, int], tuple[int, int]]:
    """A wall across a 41 x 61 map with a gap of ``width`` cells; a start and a goal beyond."""
    occupied = np.zeros((41, 61), bool)
    occupied[:, 30] = True
    top = 20 - width // 2
    occupied[top:top + width, 30] = False
    return occupied, (20, 10), (20, 50)


@pytest.mark.parametrize('r', [2, 3, 5])
def test_a_passage_of_2r_plus_1_cells_stays_open_and_a_narrower_one_closes(r: int) -> None:
    for width, open_ in ((2 * r + 1, True), (2 * r, False), (2 * r - 1, False)):
        occupied, start, goal = _passage(width)
        space = grow(occupied, float(r))
        field = solve(space, goal)
        assert bool(field.reachable[start]) is open_, (r, width)
        if not open_:  # paper Fig. 25: the start's side has a zero field
            assert not field.vx[:, :30].any() and not field.vy[:, :30].any()


def test_the_own_footprint_stays_free_and_leads_out_into_the_free_space() -> None:
    occupied = np.zeros((40, 60), bool)
    occupied[10, 5:55] = True  # a wall, the UGV (radius 4) 5 cells above it: inside the growth
    robot, body, growth = (15.0, 30.0), 4.0, 6.0
    space = configuration_space(occupied, growth=growth, robot=robot, footprint=body)
    footprint = ~free_disc(np.ones_like(occupied), robot, radius=body)
    assert grow(occupied, growth)[footprint].any() and not space[footprint].any()
    labels, _ = ndimage.label(~space)
    assert labels[15, 30] == labels[30, 30]  # the footprint reaches the free side
    field = solve(space, (30, 30))
    assert field.reachable[15, 30] and field.vy[15, 30] > 0.5  # pulled away from the wall
    assert np.array_equal(configuration_space(occupied, growth=growth),
                          grow(occupied, growth))


def test_a_footprint_boxed_in_by_a_closed_passage_is_cut_off() -> None:
    occupied = np.zeros((40, 60), bool)
    occupied[17, :] = True  # a passage of 5 free rows: closed for a growth of 3
    occupied[23, :] = True
    space = configuration_space(occupied, growth=3.0, robot=(20.0, 30.0), footprint=2.0)
    assert not space[20, 30]
    field = solve(space, (32, 30))
    assert not field.reachable[20, 30]


def test_free_disc_frees_only_the_disc_and_copies() -> None:
    occupied = np.ones((9, 9), bool)
    out = free_disc(occupied, (4.0, 4.0), radius=2.0)
    assert occupied.all()
    assert out.sum() == 81 - 13  # the 13 cells within 2 of the centre
    assert np.array_equal(free_disc(occupied, (50.0, 50.0), radius=2.0), occupied)
