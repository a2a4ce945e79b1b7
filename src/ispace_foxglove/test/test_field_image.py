"""The field picture: hue is the direction in the map frame, black where it is undefined."""

from __future__ import annotations

import numpy as np
import pytest
from ispace_foxglove.field_image import direction_hue, field_rgb, hsv_to_rgb8


def test_the_primary_directions_have_their_colours():
    angles = np.radians([0, 60, 120, 180, 240, 300])
    rgb = field_rgb(np.cos(angles)[None, :], np.sin(angles)[None, :])[0]
    want = [[255, 0, 0], [255, 255, 0], [0, 255, 0], [0, 255, 255], [0, 0, 255], [255, 0, 255]]
    assert rgb.tolist() == want


def test_rows_come_out_top_first_and_undefined_cells_black():
    vx = np.array([[1.0, 0.0], [np.nan, 0.0]])  # bottom row first
    vy = np.zeros((2, 2))
    vy[1, 1] = np.inf
    rgb = field_rgb(vx, vy)
    assert rgb.dtype == np.uint8 and rgb.shape == (2, 2, 3)
    assert rgb[1, 0].tolist() == [255, 0, 0]  # the grid's bottom-left cell: image bottom row
    assert rgb[0].tolist() == [[0, 0, 0], [0, 0, 0]]  # NaN and Inf: black
    assert rgb[1, 1].tolist() == [0, 0, 0]  # zero vector: black


def test_random_fields_keep_direction_and_brightness():
    rng = np.random.default_rng(3)
    theta = rng.uniform(-np.pi, np.pi, (7, 11))
    length = rng.uniform(0.0, 1.5, (7, 11))
    rgb = field_rgb(length * np.cos(theta), length * np.sin(theta)).astype(float)
    grid_rgb = rgb[::-1]
    # value: the largest channel is the length clipped to 1; hue back from the picture
    assert np.allclose(grid_rgb.max(axis=-1) / 255, np.clip(length, 0, 1), atol=1 / 255)
    r, g, b = (grid_rgb[..., k] for k in range(3))
    hue = np.degrees(np.arctan2(np.sqrt(3) * (g - b), 2 * r - g - b)) % 360
    bright = length > 0.2
    err = (hue - np.degrees(theta) % 360 + 180) % 360 - 180
    assert np.abs(err[bright]).max() < 5.0  # the hexagonal hue model vs the true angle


def test_hue_wraps_and_shapes_are_checked():
    assert direction_hue(np.array([1.0]), np.array([-1e-300]))[0] == 0.0
    assert direction_hue(np.array([0.0]), np.array([-1.0]))[0] == pytest.approx(270.0)
    assert hsv_to_rgb8(np.array([360.0]), np.array([2.0])).tolist() == [[255, 0, 0]]
    with pytest.raises(ValueError, match='one shape'):
        field_rgb(np.zeros((2, 3)), np.zeros((3, 2)))
    with pytest.raises(ValueError, match='one shape'):
        field_rgb(np.zeros(4), np.zeros(4))
