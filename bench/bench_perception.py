"""Perception timing: the node as the loop runs it, its stages, detect_edges vs Canny, eq. (12).

Targets: the node's callback as the loop runs it <= 5 ms per frame at 320 x 240 and
<= 20 ms at 640 x 480. Measured on frames as the camera renders them in a run (the default
world with the UGV driving through it, the camera's sensor noise on at the Case 5 level,
JPEG at the camera's default quality): each frame is published by another node of the same
Context and delivered to the perception node by an executor, and the figure is the
executor's handler of the perception node's subscription (taking and deserialising the
message, decoding, edges, marker search, edge map, and publishing the edge map, the pose
and ~/robots to subscribers). The stages are then timed alone on the same frames. Also
reported: detect_edges against cv2.Canny, and the paper's eq. (12) k = time(20 x 20
template matching over the frame) / time(detect_edges) (the paper estimates k = 7.3 from
operation counts). OpenCV runs on one thread (``--threads`` to change it), as the
perception process does.
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable, Sequence

import cv2
import numpy as np
import rclpy
from geometry_msgs.msg import PoseArray, PoseStamped
from ispace_camera.camera_node import PARAMS as CAMERA_PARAMS
from ispace_camera.render import RenderConfig, render_overhead
from ispace_common.conversions import array_to_occupancy_grid, sec_to_stamp
from ispace_common.image_codec import decode_bgr, encode_jpeg
from ispace_common.qos import LATCHED_QOS, NEWEST_FRAME_QOS, SENSOR_QOS
from ispace_perception.edge_map import EdgeMapConfig, occupancy_cells, robot_edge_map
from ispace_perception.edges import detect_edges, detect_edges_bgr
from ispace_perception.localise import detect_robots
from ispace_perception.perception_node import PerceptionNode
from ispace_perception.templates import disc_template, match_template
from ispace_sim.world import load_world
from nav_msgs.msg import OccupancyGrid
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from sensor_msgs.msg import CompressedImage
from std_msgs.msg import Header

SIZES = ((320, 240), (640, 480))
TARGET_MS = {320: 5.0, 640: 20.0}
NOISE_STD = 4.0  # [grey levels] the Case 5 sensor noise (``ispace run --camera-noise 4``)
JPEG_QUALITY = next(p.default for p in CAMERA_PARAMS if p.name == 'jpeg_quality')
FRAMES = 40  # distinct frames, cycled


def quantiles_ms(times: Sequence[float]) -> tuple[float, float]:
    """(median, p90) [ms] of durations [s]."""
    return 1e3 * statistics.median(times), 1e3 * float(np.quantile(times, 0.9))


def timed(fn: Callable[[int], object], repeats: int) -> tuple[float, float]:
    """(median, p90) [ms] of ``repeats`` calls ``fn(k)``, after one warm-up call."""
    fn(0)
    times = []
    for k in range(repeats):
        t0 = time.perf_counter()
        fn(k)
        times.append(time.perf_counter() - t0)
    return quantiles_ms(times)


def camera_frames(width: int, height: int) -> list[np.ndarray]:
    """Frames of the default world as the camera renders them, the UGV along a path."""
    world = load_world('default')
    robot = world.robots[0]
    cfg = RenderConfig(width_px=width, height_px=height, noise_std=NOISE_STD)
    rng = np.random.default_rng(0)
    (x0, y0, th0), (x1, y1) = robot.start, robot.goal or (3.5, 2.5)
    frames = []
    for k in range(FRAMES):
        f = k / (FRAMES - 1)
        pose = (x0 + f * (x1 - x0), y0 + f * (y1 - y0), th0 + 2.0 * f)
        frames.append(render_overhead(world, {robot.id: pose}, config=cfg, rng=rng))
    return frames


def bench_delivered(jpegs: list[bytes], width: int, repeats: int,
                    context: Context) -> tuple[tuple[float, float], tuple[float, float], int]:
    """The perception node's subscription as an executor runs it, and the direct call.

    :returns: (median, p90) [ms] of the delivered handler, of ``on_compressed`` called
        directly on the same messages, and the frames whose pose was missing.
    """
    node = PerceptionNode(context=context, parameter_overrides=[
        Parameter('transport', value='compressed'), Parameter('stats_period', value=0.0)])
    probe = rclpy.create_node('probe', context=context)
    pub = probe.create_publisher(CompressedImage, 'nc/camera/image_raw/compressed',
                                 NEWEST_FRAME_QOS)
    outputs: list[object] = []
    probe.create_subscription(OccupancyGrid, 'edge_map', outputs.append, LATCHED_QOS)
    probe.create_subscription(PoseStamped, 'ugv_pose', outputs.append, SENSOR_QOS)
    probe.create_subscription(PoseArray, 'perception/robots', outputs.append, SENSOR_QOS)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    executor.add_node(probe)
    messages = [CompressedImage(header=Header(frame_id='camera', stamp=sec_to_stamp(1.0 + k)),
                                format='jpeg', data=data) for k, data in enumerate(jpegs)]
    delivered = []
    deadline = time.monotonic() + 60.0
    for k in range(repeats + 1):
        pub.publish(messages[k % len(messages)])
        while time.monotonic() < deadline:  # run callbacks until perception's has run
            handler, _entity, owner = executor.wait_for_ready_callbacks(timeout_sec=1.0)
            t0 = time.perf_counter()
            handler()
            took = time.perf_counter() - t0
            if owner is node:
                if k:  # the first is the warm-up
                    delivered.append(took)
                break
    direct = timed(lambda k: node.on_compressed(messages[k % len(messages)]), repeats)
    missing = node.pose_missing
    executor.shutdown()
    probe.destroy_node()
    node.destroy_node()
    return quantiles_ms(delivered), direct, missing


def bench_stages(frames: list[np.ndarray], jpegs: list[bytes], width: int,
                 repeats: int) -> dict[str, tuple[float, float]]:
    """Each stage of the callback alone on the same frames: (median, p90) [ms]."""
    resolution = 4.0 / width
    decoded = [decode_bgr(j) for j in jpegs]
    config = EdgeMapConfig()
    edges = [detect_edges_bgr(f, config.edges) for f in decoded]
    robots = [detect_robots(f, resolution, config=config.markers) for f in decoded]
    n = len(decoded)
    own = [next((r for r in rs if r.marker_id == 0), None) for rs in robots]
    maps = [robot_edge_map(e, o, resolution=resolution, config=config)
            for e, o in zip(edges, own, strict=True)]
    header = Header(frame_id='map', stamp=sec_to_stamp(1.0))
    return {
        'JPEG decode': timed(lambda k: decode_bgr(jpegs[k % n]), repeats),
        'edges (3-channel LoG, contrast)': timed(
            lambda k: detect_edges_bgr(decoded[k % n], config.edges), repeats),
        'marker search and pose': timed(
            lambda k: detect_robots(decoded[k % n], resolution, config=config.markers),
            repeats),
        'footprint and grid cells': timed(
            lambda k: occupancy_cells(robot_edge_map(edges[k % n], own[k % n],
                                                     resolution=resolution, config=config)),
            repeats),
        'OccupancyGrid message': timed(
            lambda k: array_to_occupancy_grid(occupancy_cells(maps[k % n]), resolution,
                                              header=header, stamp=header.stamp), repeats),
    }


def bench_size(width: int, height: int, *, context: Context) -> tuple[list[str], bool]:
    """The Markdown rows of one frame size, and whether its target is met."""
    frames = camera_frames(width, height)
    jpegs = [encode_jpeg(f, JPEG_QUALITY) for f in frames]
    reps = 200 if width == 320 else 60
    delivered, direct, missing = bench_delivered(jpegs, width, reps, context)
    stages = bench_stages(frames, jpegs, width, reps)
    met = delivered[0] <= TARGET_MS[width]
    size = f'{width} x {height}'
    rows = [f'| {size} | **node, delivered by the executor** | **{delivered[0]:.2f}** | '
            f'{delivered[1]:.2f} | <= {TARGET_MS[width]:.0f}: {"met" if met else "NOT met"} |',
            f'| {size} | node callback called directly | {direct[0]:.2f} | {direct[1]:.2f} | |']
    rows += [f'| {size} | {name} | {m:.2f} | {p:.2f} | |' for name, (m, p) in stages.items()]
    if missing:
        rows.append(f'| {size} | (pose missing in {missing} frames) | | | |')
    return rows, met


def bench_baselines(width: int, height: int) -> tuple[str, str]:
    """detect_edges vs Canny, and eq. (12), rows for one frame size."""
    img = decode_bgr(encode_jpeg(camera_frames(width, height)[FRAMES // 2], JPEG_QUALITY))
    gray = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
    reps = 100 if width == 320 else 40
    t_bgr = timed(lambda k: detect_edges_bgr(img), reps)[0]
    t_gray = timed(lambda k: detect_edges(gray), reps)[0]
    t_canny = timed(lambda k: cv2.Canny(gray, 50, 150), reps)[0]
    row_edges = (f'| {width} x {height} | {t_bgr:.2f} | {t_gray:.2f} | {t_canny:.2f} | '
                 f'{t_bgr / t_canny:.1f} | {t_gray / t_canny:.1f} |')
    tmpl = disc_template(20)
    grayf = gray.astype(np.float32)
    t_tm = timed(lambda k: match_template(gray, tmpl), reps)[0]
    t_tm_direct = timed(lambda k: cv2.filter2D(grayf, -1, tmpl), reps)[0]
    row_k = (f'| {width} x {height} | {t_tm:.2f} | {t_tm_direct:.2f} | {t_gray:.2f} | '
             f'{t_tm / t_gray:.2f} | {t_tm / t_bgr:.2f} |')
    return row_edges, row_k


def main() -> int:
    """Print the perception tables; the exit status."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--threads', type=int, default=1, help='OpenCV threads (default 1)')
    args = parser.parse_args()
    cv2.setNumThreads(args.threads)
    rows_node, rows_edges, rows_k = [], [], []
    context = Context()
    rclpy.init(context=context)
    ok = True
    try:
        for width, height in SIZES:
            rows, met = bench_size(width, height, context=context)
            rows_node += rows
            ok &= met
            row_edges, row_k = bench_baselines(width, height)
            rows_edges.append(row_edges)
            rows_k.append(row_k)
    finally:
        rclpy.shutdown(context=context)
    print(f'### Perception: the node per frame as the loop runs it (noise {NOISE_STD:g}, JPEG '
          f'q{JPEG_QUALITY}, OpenCV threads {args.threads})\n')
    print('| frame | what | median ms | p90 ms | target |')
    print('|---|---|---|---|---|')
    print('\n'.join(rows_node))
    print('\n### Perception: detect_edges vs cv2.Canny (median ms)\n')
    print('| frame | detect_edges BGR (max of 3 channels) | detect_edges grey | cv2.Canny grey '
          '| ratio BGR / Canny | ratio grey / Canny |')
    print('|---|---|---|---|---|---|')
    print('\n'.join(rows_edges))
    print('\n### Perception: eq. (12), 20 x 20 template matching vs detect_edges (same frame)\n')
    print('| frame | matchTemplate 20x20 ms | filter2D 20x20 ms | detect_edges grey ms | '
          'k = TM / edges grey | k = TM / edges BGR |')
    print('|---|---|---|---|---|---|')
    print('\n'.join(rows_k))
    print('\nThe paper estimates k = 7.3 from operation counts of direct convolution; OpenCV '
          'computes 20 x 20 correlations by DFT and the separable 7-tap filters in O(7) per '
          'pixel, so the measured k is of a different pair of implementations.')
    print(f'\nnode targets: {"all met" if ok else "NOT all met"}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
