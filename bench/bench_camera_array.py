"""Camera array (2 x 2 of 320 x 240) against one camera: pose error, seams, cost per frame.

Frames as the camera renders them (the camera's noise at ``--noise``, JPEG q65). Reported:

- pose error (RMS and max over random poses in the default world, the robot off the
  obstacles) of ``array_frame`` and of one camera's ``process_frame``;
- seam continuity: a robot driven across the vertical seam, the horizontal one and the
  four-view corner in 6 mm steps, the largest per-frame excess of its estimated motion over
  its true motion, for both ``merge`` rules;
- wall gaps: the longest run of a thin wall's boundary cells with no edge within a cell,
  walls across the seams of random slant;
- time per frame (median, one OpenCV thread): render, JPEG decode, perception.

Run: ``.venv/bin/python bench/bench_camera_array.py [--poses 200] [--noise 2]``.
"""

from __future__ import annotations

import argparse
import math
import statistics
import time
from collections.abc import Callable

import cv2
import numpy as np
from ispace_camera.camera_array import render_array
from ispace_camera.render import RenderConfig, boundary_pixels, obstacle_mask, render_overhead
from ispace_common.camera_array import grid_views
from ispace_common.image_codec import decode_bgr, encode_jpeg
from ispace_perception.edge_map import process_frame
from ispace_perception.mosaic import WorkspaceGrid, array_frame
from ispace_sim.world import load_world, parse_world

ARRAY = grid_views(4.0, 3.0, 2, 2)
RES = max(v.resolution() for v in ARRAY.views)
GRID = WorkspaceGrid(width=4.0, height=3.0, resolution=RES)


def _median_ms(fn: Callable[[], object], n: int = 30) -> float:
    fn()
    times = []
    for _ in range(n):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return 1e3 * statistics.median(times)


def pose_errors(n: int, camera: RenderConfig, rng: np.random.Generator) -> None:
    """RMS and max position / heading error, array vs one camera."""
    world = load_world('default')
    clear = obstacle_mask(world, RenderConfig(width_px=400, height_px=300))
    errors: dict[str, list[tuple[float, float]]] = {'array': [], 'single': []}
    misses = {'array': 0, 'single': 0}
    while len(errors['single']) + misses['single'] < n:
        x, y = rng.uniform(0.15, 3.85), rng.uniform(0.15, 2.85)
        r, c = int(300 - y * 100), int(x * 100)
        if clear[max(0, r - 25):r + 25, max(0, c - 25):c + 25].any():
            continue  # keep the body off the obstacles
        pose = (float(x), float(y), float(rng.uniform(-math.pi, math.pi)))
        tiled = decode_bgr(encode_jpeg(render_array(world, {'ugv0': pose}, ARRAY,
                                                    config=camera, rng=rng), 65))
        one = decode_bgr(encode_jpeg(render_overhead(world, {'ugv0': pose}, config=camera,
                                                     rng=rng), 65))
        results = {'array': array_frame(tiled, ARRAY, GRID, marker_id=0).own,
                   'single': process_frame(one, 4.0 / 320, marker_id=0).own}
        for key, own in results.items():
            if own is None:
                misses[key] += 1
                continue
            dth = (own.theta - pose[2] + math.pi) % (2 * math.pi) - math.pi
            errors[key].append((math.hypot(own.x - pose[0], own.y - pose[1]), abs(dth)))
    for key, errs in errors.items():
        e = np.array(errs)
        print(f'  {key:6s}: position RMS {100 * math.sqrt(np.mean(e[:, 0] ** 2)):.3f} cm, '
              f'max {100 * e[:, 0].max():.3f} cm; heading RMS '
              f'{math.degrees(math.sqrt(np.mean(e[:, 1] ** 2))):.2f} deg; '
              f'not found {misses[key]} of {n}')


def seam_steps(camera: RenderConfig, rng: np.random.Generator) -> None:
    """Largest per-frame excess motion of the estimate across the seams, per merge rule."""
    world = parse_world({'workspace': {'width': 4.0, 'height': 3.0},
                         'robots': [{'id': 'ugv0', 'start': [0.5, 0.5, 0.0]}]})
    crossings = {'vertical seam': ((1.8, 0.8), (1.0, 0.0)),
                 'horizontal seam': ((3.0, 1.3), (0.0, 1.0)),
                 'corner': ((1.75, 1.25), (1 / math.sqrt(2), 1 / math.sqrt(2)))}
    for merge in ('mean', 'farthest'):
        for name, (start, direction) in crossings.items():
            worst, errs, lost = 0.0, [], 0
            for trial in range(3):
                prev = None
                theta = float(rng.uniform(-math.pi, math.pi))
                for k in range(70):
                    p = np.array(start) + (k * 0.006 + 0.01 * trial) * np.array(direction)
                    pose = (float(p[0]), float(p[1]), theta + 0.003 * k)
                    tiled = decode_bgr(encode_jpeg(render_array(world, {'ugv0': pose}, ARRAY,
                                                                config=camera, rng=rng), 65))
                    own = array_frame(tiled, ARRAY, GRID, marker_id=0, merge=merge).own
                    if own is None:
                        lost += 1
                        prev = None
                        continue
                    est = np.array([own.x, own.y])
                    errs.append(float(np.hypot(*(est - p))))
                    if prev is not None:
                        worst = max(worst, float(np.hypot(*((est - prev[0]) - (p - prev[1])))))
                    prev = (est, p)
            rms = 100 * math.sqrt(float(np.mean(np.square(errs))))
            print(f'  {merge:8s} {name:15s}: max excess step {100 * worst:.3f} cm '
                  f'({worst / RES:.2f} cell), RMS error {rms:.3f} cm, lost {lost} frames')


def wall_gaps(camera: RenderConfig, rng: np.random.Generator, n: int = 20) -> None:
    """The longest unseen run of a thin wall's boundary, walls across the seams."""
    gaps = []
    rows, cols = GRID.shape
    for i in range(n):
        yaw = float(rng.uniform(-0.7, 0.7)) + (math.pi / 2 if i % 2 else 0.0)
        centre = [2.0 + float(rng.uniform(-0.3, 0.3)), 1.5 + float(rng.uniform(-0.3, 0.3))]
        world = parse_world({'workspace': {'width': 4.0, 'height': 3.0}, 'obstacles': [
            {'type': 'rectangle', 'center': centre, 'yaw': yaw, 'color': 'red',
             'size': [1.4, float(rng.uniform(0.03, 0.08))]}]})
        tiled = decode_bgr(encode_jpeg(render_array(world, {}, ARRAY, config=camera,
                                                    rng=rng), 65))
        edges = array_frame(tiled, ARRAY, GRID, marker_id=0).edge_map
        boundary = boundary_pixels(obstacle_mask(world, RenderConfig(width_px=cols,
                                                                     height_px=rows)))
        near = cv2.dilate(edges.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
        count, _, stats, _ = cv2.connectedComponentsWithStats(
            (boundary & ~near).astype(np.uint8), connectivity=8)
        gaps.append(int(stats[1:, cv2.CC_STAT_AREA].max()) if count > 1 else 0)
    print(f'  {n} walls: longest gap {max(gaps)} cells; walls with any gap '
          f'{sum(g > 0 for g in gaps)}')


def timing(camera: RenderConfig, rng: np.random.Generator) -> None:
    """Median time per frame of the stages, one camera vs the array."""
    world = load_world('default')
    pose = {'ugv0': world.robot('ugv0').start}
    one = encode_jpeg(render_overhead(world, pose, config=camera, rng=rng), 65)
    tiled = encode_jpeg(render_array(world, pose, ARRAY, config=camera, rng=rng), 65)
    one_bgr, tiled_bgr = decode_bgr(one), decode_bgr(tiled)
    rows = [
        ('render', lambda: render_overhead(world, pose, config=camera, rng=rng),
         lambda: render_array(world, pose, ARRAY, config=camera, rng=rng)),
        ('JPEG decode', lambda: decode_bgr(one), lambda: decode_bgr(tiled)),
        ('perception', lambda: process_frame(one_bgr, 4.0 / 320, marker_id=0),
         lambda: array_frame(tiled_bgr, ARRAY, GRID, marker_id=0)),
    ]
    print(f'  JPEG q65: one camera {len(one)} B, 2 x 2 tiled {len(tiled)} B')
    for name, single, array in rows:
        print(f'  {name:12s}: one camera {_median_ms(single):6.2f} ms, '
              f'2 x 2 {_median_ms(array):6.2f} ms')


def main() -> None:
    """Print the figures."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--poses', type=int, default=200)
    ap.add_argument('--noise', type=float, default=2.0, help='sensor noise std [grey levels]')
    ap.add_argument('--seed', type=int, default=0)
    args = ap.parse_args()
    cv2.setNumThreads(1)
    camera = RenderConfig(noise_std=args.noise)
    rng = np.random.default_rng(args.seed)
    print(f'2 x 2 array of 320 x 240 views, grid {GRID.shape[1]} x {GRID.shape[0]} cells of '
          f'{100 * RES:.3f} cm; one camera 320 x 240 at 1.25 cm')
    print('pose error:')
    pose_errors(args.poses, camera, rng)
    print(f'seams (a cell is {100 * RES:.3f} cm):')
    seam_steps(camera, rng)
    print('walls across seams:')
    wall_gaps(camera, rng)
    print('time per frame:')
    timing(camera, rng)


if __name__ == '__main__':
    main()
