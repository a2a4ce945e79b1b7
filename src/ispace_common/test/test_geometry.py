"""Pixel, map and cell conversions: round trips, the bottom-row-first flip, the origin."""

from __future__ import annotations

import math

import numpy as np
import pytest
from ispace_common.geometry import (
    bilinear,
    cell_to_map,
    grid_to_image,
    image_to_grid,
    map_to_cell,
    map_to_pixel,
    nearest_cell,
    pixel_to_map,
    quaternion_to_yaw,
    wrap_angle,
    yaw_to_quaternion,
)

G_D = 0.0125  # [m/px], 4 m x 3 m at 320 x 240
H = 240


def test_pixel_centres_of_the_default_view() -> None:
    x, y = pixel_to_map(0, 0, G_D, H)  # top-left pixel
    assert (float(x), float(y)) == pytest.approx((0.5 * G_D, 3.0 - 0.5 * G_D))
    x, y = pixel_to_map(319, 239, G_D, H)  # bottom-right pixel
    assert (float(x), float(y)) == pytest.approx((4.0 - 0.5 * G_D, 0.5 * G_D))


def test_pixel_and_map_round_trip() -> None:
    rng = np.random.default_rng(1)
    u, v = rng.uniform(-0.5, 319.5, 500), rng.uniform(-0.5, 239.5, 500)
    x, y = pixel_to_map(u, v, G_D, H)
    u2, v2 = map_to_pixel(x, y, G_D, H)
    np.testing.assert_allclose(u2, u, atol=1e-9)
    np.testing.assert_allclose(v2, v, atol=1e-9)


@pytest.mark.parametrize('origin', [(0.0, 0.0), (-1.5, 2.25)])
def test_cell_and_map_round_trip_with_origin(origin: tuple[float, float]) -> None:
    rng = np.random.default_rng(2)
    r, c = rng.uniform(-0.5, 239.5, 300), rng.uniform(-0.5, 319.5, 300)
    x, y = cell_to_map(r, c, G_D, origin=origin)
    r2, c2 = map_to_cell(x, y, G_D, origin=origin)
    np.testing.assert_allclose(r2, r, atol=1e-9)
    np.testing.assert_allclose(c2, c, atol=1e-9)


def test_a_cell_covers_its_square_and_the_origin_shifts_it() -> None:
    # Cell (r, c) covers x in [c, c + 1) G_D and y in [r, r + 1) G_D from the origin.
    assert nearest_cell(0.0, 0.0, G_D) == (0, 0)
    assert nearest_cell(G_D * 0.99, G_D * 0.01, G_D) == (0, 0)
    assert nearest_cell(G_D * 1.01, G_D * 2.5, G_D) == (2, 1)
    assert nearest_cell(1.0 + G_D * 1.01, -2.0 + G_D * 2.5, G_D, origin=(1.0, -2.0)) == (2, 1)
    x, y = cell_to_map(0, 0, G_D, origin=(1.0, -2.0))
    assert (float(x), float(y)) == pytest.approx((1.0 + G_D / 2, -2.0 + G_D / 2))


def test_grid_row_r_is_image_row_h_minus_1_minus_r() -> None:
    image = np.arange(4 * 3).reshape(4, 3)
    grid = image_to_grid(image)
    for r in range(4):
        np.testing.assert_array_equal(grid[r], image[4 - 1 - r])
    np.testing.assert_array_equal(grid_to_image(grid), image)
    assert np.shares_memory(grid, image)  # a view, no copy


def test_a_pixel_and_its_grid_cell_are_the_same_map_point() -> None:
    # Pixel (u, v) of the image is grid cell (H - 1 - v, u) of image_to_grid(image).
    for u, v in [(0, 0), (17, 5), (319, 239)]:
        x, y = pixel_to_map(u, v, G_D, H)
        assert nearest_cell(float(x), float(y), G_D) == (H - 1 - v, u)


def test_angles_wrap_and_quaternions_round_trip() -> None:
    assert float(wrap_angle(3 * math.pi)) == pytest.approx(-math.pi)
    assert float(wrap_angle(-math.pi)) == pytest.approx(-math.pi)
    assert float(wrap_angle(0.5)) == pytest.approx(0.5)
    for yaw in np.linspace(-math.pi + 1e-6, math.pi - 1e-6, 37):
        q = yaw_to_quaternion(float(yaw))
        assert math.isclose(sum(v * v for v in q), 1.0)
        assert quaternion_to_yaw(*q) == pytest.approx(float(yaw), abs=1e-12)


def test_bilinear_is_exact_on_a_plane_and_zero_off_the_grid() -> None:
    rows, cols = np.mgrid[0:5, 0:7]
    plane = 2.0 * rows - 0.5 * cols + 1.0
    assert bilinear(plane, 1.25, 3.5) == pytest.approx(2.0 * 1.25 - 0.5 * 3.5 + 1.0)
    assert bilinear(plane, 4.0, 6.0) == pytest.approx(plane[4, 6])
    assert bilinear(plane, -0.4, 0.0) == pytest.approx(plane[0, 0])  # clamped to centres
    assert bilinear(plane, -0.6, 0.0) == 0.0
    assert bilinear(plane, 0.0, 6.6) == 0.0
