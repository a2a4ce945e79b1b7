"""detect_edges: kernel normalisation, a synthetic step, and rendered frames of every world."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from ispace_camera.render import (
    RenderConfig,
    boundary_pixels,
    obstacle_mask,
    render_overhead,
    robot_mask,
)
from ispace_common.image_codec import jpeg_roundtrip
from ispace_perception.edges import (
    EdgeConfig,
    detect_edges,
    detect_edges_bgr,
    gaussian_kernels,
    gradient_magnitude,
    laplacian_of_gaussian,
    zero_crossings,
)
from ispace_sim.world import WORLD_NAMES, load_world

# Noise, JPEG q50 (always) and the Case 5 lighting changes.
VARIATIONS = {
    'noise': dict(noise_std=4.0),
    'dark_gamma': dict(gain=0.5, gamma=1.6, noise_std=3.0),
    'dark_flat': dict(gain=0.5, gamma=0.6, noise_std=3.0),
    'bright': dict(gain=1.5, gamma=1.6, noise_std=3.0),
    'gradient': dict(gradient=0.8, gain=0.8, gamma=1.3, noise_std=3.0),
}


def test_kernels_are_normalised():
    g, d1, d2 = gaussian_kernels(1.0, 0)
    assert len(g) == 7  # the paper's 7 x 7 at sigma = 1
    x = np.arange(7) - 3.0
    assert g.sum() == pytest.approx(1.0, abs=1e-6)
    assert np.sum(x * d1) == pytest.approx(1.0, abs=1e-5)
    assert d2.sum() == pytest.approx(0.0, abs=1e-6)
    assert np.sum(x**2 / 2 * d2) == pytest.approx(1.0, abs=1e-5)


def test_flat_image_has_no_edges_and_ramp_has_unit_slope():
    flat = np.full((30, 40), 120, np.uint8)
    assert not detect_edges(flat, contrast=0.0).any()
    assert np.allclose(laplacian_of_gaussian(flat), 0.0, atol=1e-3)
    ramp = np.tile(np.arange(40, dtype=np.float32) * 2.0, (30, 1))
    assert np.allclose(gradient_magnitude(ramp)[5:-5, 5:-5], 2.0, atol=1e-3)


def test_step_edge_is_located_and_contrast_thresholds_it():
    img = np.full((40, 40), 50.0, np.float32)
    img[:, 20:] = 150.0  # a vertical step between columns 19 and 20
    edges = detect_edges(img, sigma=1.0, contrast=8.0)
    cols = np.nonzero(edges[10:30].any(axis=0))[0]
    assert set(cols) <= {19, 20} and edges[10:30].sum() == 20  # one pixel per row
    peak = 100.0 / np.sqrt(2 * np.pi)  # h / (sigma sqrt(2 pi)) on the step itself
    half_px = peak * np.exp(-1 / 8)  # the pixel centres are 0.5 px from the step
    assert gradient_magnitude(img)[20, 19:21].max() == pytest.approx(half_px, rel=0.06)
    assert not detect_edges(img, sigma=1.0, contrast=peak * 1.1).any()


def test_colour_edge_of_floor_luminance_needs_the_channel_max():
    floor, yellow = (178, 190, 196), (40, 200, 220)  # BGR, nearly the same luminance
    img = np.zeros((40, 40, 3), np.uint8)
    img[:] = floor
    img[10:30, 10:30] = yellow
    assert detect_edges_bgr(img, EdgeConfig(channels='max'))[10:30, 9:11].any(axis=1).all()
    assert not detect_edges_bgr(img, EdgeConfig(channels='gray', contrast=8.0)).any()


def _frame(world_name: str, variation: str) -> tuple:
    world = load_world(world_name)
    poses = {r.id: r.start for r in world.robots}
    cfg = RenderConfig(**VARIATIONS[variation], seed=7)
    img = jpeg_roundtrip(render_overhead(world, poses, config=cfg), 50)
    return world, poses, cfg, img


@pytest.mark.parametrize('world_name', WORLD_NAMES)
def test_rendered_frames_recall_and_false_edges(world_name):
    for variation in VARIATIONS:
        world, poses, cfg, img = _frame(world_name, variation)
        edges = detect_edges_bgr(img)
        obstacles = obstacle_mask(world, cfg)
        robots = robot_mask(world, poses, config=cfg)
        truth = boundary_pixels(obstacles)
        near_edge = cv2.dilate(edges.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
        if truth.any():
            recall = (near_edge & truth).sum() / truth.sum()
            assert recall >= 0.95, (variation, recall)
        # Any true boundary: obstacles, robot bodies and the markers inside them.
        boundaries = truth | boundary_pixels(robots)
        dist = cv2.distanceTransform((~boundaries).astype(np.uint8), cv2.DIST_L2, 5)
        near_robot = cv2.dilate(robots.astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
        free = ~obstacles & ~robots
        false_rate = (edges & (dist > 2) & ~near_robot).sum() / free.sum()
        assert false_rate <= 0.02, (variation, false_rate)


def test_uint8_float_and_grey_inputs_agree():
    _, _, _, img = _frame('default', 'noise')
    gray = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
    a = detect_edges(gray)
    b = detect_edges(gray.astype(np.float64))
    assert a.shape == gray.shape and a.dtype == bool
    assert np.array_equal(a, b)
    assert np.array_equal(detect_edges_bgr(img, EdgeConfig(channels='gray')), a)


@pytest.mark.parametrize('channels', [1, 3, 5])
def test_the_compiled_pass_gives_the_reference_edges_bit_for_bit(channels):
    """detect_edges equals zero_crossings(LoG) & gradient >= zeta, any channel (the reference)."""
    _, _, _, img = _frame('cluttered', 'gradient')
    image = np.concatenate([img, img[:, :, :2] // 2], axis=2)[:, :, :channels]
    for contrast in (0.0, 8.0, 20.0):
        expected = np.zeros(img.shape[:2], bool)
        for k in range(channels):
            plane = image[:, :, k].astype(np.float32)
            expected |= zero_crossings(laplacian_of_gaussian(plane)) & (
                gradient_magnitude(plane) >= contrast)
        assert np.array_equal(detect_edges(image, contrast=contrast), expected), contrast


def test_bad_config_and_shape_raise():
    with pytest.raises(ValueError):
        EdgeConfig(sigma=0.0)
    with pytest.raises(ValueError):
        EdgeConfig(ksize=4)
    with pytest.raises(ValueError):
        detect_edges(np.zeros(5))
