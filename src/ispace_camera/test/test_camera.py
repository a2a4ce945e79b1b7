"""The overhead camera: marker at the true pixel, rate in sim time, real sources."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from ispace_camera.camera_node import CameraNode
from ispace_camera.render import (
    RenderConfig,
    boundary_pixels,
    obstacle_mask,
    render_overhead,
)
from ispace_common.conversions import image_to_array, pose_to_xyyaw, stamp_to_sec
from ispace_common.geometry import map_to_pixel
from ispace_common.image_codec import jpeg_roundtrip
from ispace_common.qos import SENSOR_QOS
from ispace_common.testing import spin_until
from ispace_sim.sim_node import SimNode
from ispace_sim.world import load_world
from nav_msgs.msg import Odometry
from rclpy.parameter import Parameter
from sensor_msgs.msg import CompressedImage, Image

from ispace_common import markers


def marker_centre_px(img: np.ndarray, marker_id: int = 0) -> tuple[float, float]:
    """Sub-pixel (u, v) of the robot centre from its two marker discs' colour centroids."""
    def centroid(bgr: tuple[int, int, int]) -> np.ndarray:
        dist = np.abs(img.astype(int) - np.array(bgr)).sum(axis=2)
        weight = np.clip(1.0 - dist / 120.0, 0.0, 1.0)
        # Only near the dark body: keeps same-hue obstacles out.
        ys, xs = np.nonzero(weight > 0.5)
        assert len(xs), f'no pixels of colour {bgr}'
        cx, cy = np.median(xs), np.median(ys)
        yy, xx = np.mgrid[: img.shape[0], : img.shape[1]]
        weight[(xx - cx) ** 2 + (yy - cy) ** 2 > 36] = 0
        return np.array([(weight * xx).sum(), (weight * yy).sum()]) / weight.sum()

    rear = centroid(markers.MARKER_PALETTE_BGR[marker_id])
    front = centroid(markers.HEADING_BGR)
    centre = rear + markers.CENTRE_FRACTION * (front - rear)
    return float(centre[0]), float(centre[1])


@pytest.mark.parametrize('pose', [(0.45, 0.45, 0.0), (2.0, 1.3, 2.1), (3.3, 2.6, -1.0)])
def test_marker_drawn_at_the_true_pixel(pose: tuple[float, float, float]) -> None:
    world = load_world('empty')
    img = render_overhead(world, {'ugv0': pose}, config=RenderConfig())
    u, v = marker_centre_px(img)
    ue, ve = map_to_pixel(pose[0], pose[1], 4.0 / 320, 240)
    assert np.hypot(u - ue, v - ve) < 0.5


def test_obstacle_mask_boundary_is_where_the_colours_change() -> None:
    world = load_world('default')
    cfg = RenderConfig()
    mask = obstacle_mask(world, cfg)
    edge = boundary_pixels(mask)
    img = render_overhead(world, {}, config=cfg).astype(int)
    floor_colour = np.array(world.floor_bgr)
    # Inside obstacles, away from the boundary, no pixel has the floor colour.
    inner = mask & ~cv2.dilate(edge.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    assert (np.abs(img[inner] - floor_colour).sum(axis=1) > 60).all()
    assert 0.05 < mask.mean() < 0.3


def test_lighting_and_jpeg_effects_change_the_image_as_told() -> None:
    world = load_world('empty')
    base = render_overhead(world, {}, config=RenderConfig()).astype(float)
    darker = render_overhead(world, {}, config=RenderConfig(gain=0.5)).astype(float)
    assert darker.mean() == pytest.approx(base.mean() * 0.5, rel=0.02)
    grad = render_overhead(world, {}, config=RenderConfig(gradient=0.4)).astype(float)
    ratio = grad.mean(axis=(0, 2)) / base.mean(axis=(0, 2))  # per column, texture cancels
    assert ratio[0] == pytest.approx(0.8, abs=0.02) and ratio[-1] == pytest.approx(1.2, abs=0.02)
    assert (np.diff(ratio) > -0.01).all()
    noisy = render_overhead(world, {}, config=RenderConfig(noise_std=8.0, seed=1)).astype(float)
    assert (noisy - base).std() == pytest.approx(8.0, rel=0.1)
    jpeg = jpeg_roundtrip(base.astype(np.uint8), 50).astype(float)
    assert 0 < np.abs(jpeg - base).mean() < 5


def test_camera_node_frames_at_the_true_pose_and_rate_in_sim_time(ros) -> None:
    sim = ros.add(SimNode(context=ros.context, parameter_overrides=[
        Parameter('world', value='empty'), Parameter('real_time_factor', value=0.0)]))
    camera = ros.add(CameraNode(context=ros.context, parameter_overrides=[
        Parameter('use_sim_time', value=True), Parameter('rate', value=5.0)]))
    frames: list[Image] = []
    jpegs: list[CompressedImage] = []
    truth: list[Odometry] = []
    viewer = ros.node('viewer')
    viewer.create_subscription(Image, 'camera/image_raw', frames.append, SENSOR_QOS)
    viewer.create_subscription(CompressedImage, 'camera/image_raw/compressed', jpegs.append,
                               SENSOR_QOS)
    viewer.create_subscription(Odometry, 'ugv0/ground_truth', truth.append, 10)
    assert spin_until(ros.executor, lambda: sim.sim.time >= 5.0, timeout=60.0)
    assert camera.frames >= 20
    stamps = np.array([stamp_to_sec(f.header.stamp) for f in frames])
    assert len(stamps) >= 20
    assert np.diff(stamps) == pytest.approx(0.2, abs=1e-6)
    assert jpegs and jpegs[-1].format == 'jpeg' and len(jpegs[-1].data) < 30000
    # The robot stands at its start pose: its marker is at that pixel.
    img = image_to_array(frames[-1], 'bgr8')
    x, y, _ = pose_to_xyyaw(truth[-1].pose.pose)
    u, v = marker_centre_px(img)
    ue, ve = map_to_pixel(x, y, 4.0 / 320, 240)
    assert np.hypot(u - ue, v - ve) < 1.0


def test_camera_reads_an_image_folder(ros, tmp_path: Path) -> None:
    for i in range(3):
        img = np.full((240, 320, 3), 40 * (i + 1), np.uint8)
        cv2.imwrite(str(tmp_path / f'frame_{i:03d}.png'), img)
    ros.add(CameraNode(context=ros.context, parameter_overrides=[
        Parameter('source', value=str(tmp_path)), Parameter('rate', value=50.0)]))
    frames: list[Image] = []
    ros.node('viewer').create_subscription(Image, 'camera/image_raw', frames.append, SENSOR_QOS)
    assert spin_until(ros.executor, lambda: len(frames) >= 4, timeout=10.0)
    levels = [int(image_to_array(f, 'bgr8')[0, 0, 0]) for f in frames[:4]]
    assert levels == [40, 80, 120, 40]


def test_camera_refuses_a_missing_source(ros) -> None:
    from ispace_common.params import ParameterError

    with pytest.raises(ParameterError, match='source'):
        CameraNode(context=ros.context,
                   parameter_overrides=[Parameter('source', value='/nonexistent/video.mp4')])


def test_lighting_changes_while_running_and_the_frame_size_does_not(ros) -> None:
    camera = ros.add(CameraNode(context=ros.context))
    assert camera.set_parameters([Parameter('gain', value=0.5)])[0].successful
    assert camera.set_parameters([Parameter('noise_std', value=4.0)])[0].successful
    assert (camera.render_config.gain, camera.render_config.noise_std) == (0.5, 4.0)
    assert not camera.set_parameters([Parameter('gamma', value=0.0)])[0].successful
    assert camera.render_config.gamma == 1.0
    assert not camera.set_parameters([Parameter('width_px', value=640)])[0].successful
    assert camera.render_config.width_px == 320


@pytest.mark.parametrize('reliability, delivered', [('reliable', True), ('best_effort', False)])
def test_a_reliable_reader_gets_frames_unless_the_camera_is_told_best_effort(
        ros, tmp_path: Path, reliability: str, delivered: bool) -> None:
    from ispace_common.qos import COMMAND_QOS

    cv2.imwrite(str(tmp_path / 'frame.png'), np.full((240, 320, 3), 90, np.uint8))
    ros.add(CameraNode(context=ros.context, parameter_overrides=[
        Parameter('source', value=str(tmp_path)), Parameter('rate', value=50.0),
        Parameter('reliability', value=reliability)]))
    viewer = ros.node('viewer')
    # a reliable reader (RViz's default) and a best-effort one (SENSOR_QOS) side by side
    reliable: list[Image] = []
    best_effort: list[Image] = []
    viewer.create_subscription(Image, 'camera/image_raw', reliable.append, COMMAND_QOS)
    viewer.create_subscription(Image, 'camera/image_raw', best_effort.append, SENSOR_QOS)
    assert spin_until(ros.executor, lambda: len(best_effort) >= 5, timeout=20.0)
    assert (len(reliable) > 0) == delivered


def test_camera_node_renders_its_lens_at_its_size_with_the_marker_where_it_projects(
        ros) -> None:
    from ispace_common.camera_model import CameraModel

    ros.add(SimNode(context=ros.context, parameter_overrides=[
        Parameter('world', value='empty'), Parameter('real_time_factor', value=0.0)]))
    lens = dict(width_px=640, height_px=480, position=[2.0, -0.3, 3.0], look_at=[2.0, 1.5],
                fov_deg=85.0, distortion=[-0.2, 0.0, 0.0, 0.0, 0.0])
    ros.add(CameraNode(context=ros.context, parameter_overrides=[
        Parameter('use_sim_time', value=True), Parameter('rate', value=10.0),
        *(Parameter(k, value=v) for k, v in lens.items())]))
    frames: list[Image] = []
    truth: list[Odometry] = []
    viewer = ros.node('viewer')
    viewer.create_subscription(Image, 'camera/image_raw', frames.append, SENSOR_QOS)
    viewer.create_subscription(Odometry, 'ugv0/ground_truth', truth.append, 10)
    assert spin_until(ros.executor, lambda: len(frames) >= 3 and bool(truth), timeout=60.0)
    img = image_to_array(frames[-1], 'bgr8')
    assert img.shape == (480, 640, 3)
    model = CameraModel(width_px=640, height_px=480, position=(2.0, -0.3, 3.0),
                        look_at=(2.0, 1.5), fov_deg=85.0, distortion=(-0.2, 0.0, 0.0, 0.0, 0.0))
    x, y, theta = pose_to_xyyaw(truth[-1].pose.pose)
    r, h = 0.12, 0.10  # the empty world's robot: body radius, marker plane [m]
    rear = model.project([[x + markers.ID_OFFSET * r * np.cos(theta),
                           y + markers.ID_OFFSET * r * np.sin(theta), h]])[0]
    bgr = np.array(markers.MARKER_PALETTE_BGR[0])
    rows, cols = np.nonzero(np.abs(img.astype(int) - bgr).max(axis=2) <= 12)
    assert rows.size > 10
    assert np.hypot(cols.mean() - rear[0], rows.mean() - rear[1]) < 1.0


def test_camera_refuses_a_lens_with_a_real_source_or_below_the_obstacles(ros) -> None:
    from ispace_common.params import ParameterError

    with pytest.raises(ParameterError, match='position'):
        CameraNode(context=ros.context, parameter_overrides=[
            Parameter('position', value=[2.0, 1.5, 3.0]), Parameter('source', value='0')])
    with pytest.raises(ParameterError, match='position'):
        CameraNode(context=ros.context, parameter_overrides=[
            Parameter('position', value=[2.0, 1.5, 0.1])])
