"""The template-matching baseline's perception against ground truth (paper Sec. V.A).

For r_safe (``safety_radius``) on the packaged worlds and on seeded random worlds nobody
tuned on: the share of the true obstacle area the discs cover, the worst miss (the largest
distance of a true obstacle pixel from the discs: the planner's clearance margin must
exceed it), how far the discs reach beyond the obstacles (they narrow passages by that),
and the pose error of ``locate_ugv``. Frames as the camera renders them: noise 4, JPEG
q65, the UGV at its start (obstacle figures) or at random free poses (pose figures).

    .venv/bin/python bench/bench_templates.py
"""

from __future__ import annotations

import math
import time

import cv2
import numpy as np
from ispace_camera.render import RenderConfig, obstacle_mask, render_overhead, robot_mask
from ispace_common.image_codec import jpeg_roundtrip
from ispace_perception.obstacle_discs import DiscMapConfig, template_frame
from ispace_perception.templates import TemplateConfig, locate_ugv
from ispace_sim.world import World, load_world, parse_world
from ispace_sim.world_fields import COLOR_NAMES_RGB

RADII = (0.05, 0.0625, 0.075, 0.0875, 0.1)  # [m] r_safe values compared
PACKAGED = ('default', 'cluttered', 'corridor', 'barrier')
RANDOM_WORLDS = 12
POSES_PER_WORLD = 20


def random_world(seed: int) -> World:
    """A 4 m x 3 m world of 4 to 9 obstacles of random kind, size and colour.

    Circles of radius 0.06 to 0.35 m, rectangles 0.1 to 0.9 m a side, polygons of 4 to 6
    vertices 0.12 to 0.4 m from their centre: no part narrower than the 0.1 m the 20 x 20
    template can see (README: the detection limit).
    """
    rng = np.random.default_rng(seed)
    colours = sorted(COLOR_NAMES_RGB)
    obstacles = []
    for _ in range(int(rng.integers(4, 10))):
        cx, cy = float(rng.uniform(0.9, 3.6)), float(rng.uniform(0.3, 2.7))
        colour = colours[int(rng.integers(len(colours)))]
        kind = rng.integers(3)
        if kind == 0:
            obstacles.append({'type': 'circle', 'center': [cx, cy],
                              'radius': float(rng.uniform(0.06, 0.35)), 'color': colour})
        elif kind == 1:
            size = [float(rng.uniform(0.1, 0.9)), float(rng.uniform(0.1, 0.9))]
            obstacles.append({'type': 'rectangle', 'center': [cx, cy], 'size': size,
                              'yaw': float(rng.uniform(-1.5, 1.5)), 'color': colour})
        else:
            n = int(rng.integers(4, 7))
            angles = (np.arange(n) + rng.uniform(-0.25, 0.25, n)) * 2 * math.pi / n
            radius = rng.uniform(0.12, 0.4, n)
            pts = [[cx + float(r * math.cos(a)), cy + float(r * math.sin(a))]
                   for r, a in zip(radius, angles, strict=True)]
            obstacles.append({'type': 'polygon', 'points': pts, 'color': colour})
    return parse_world({
        'name': f'random{seed}', 'workspace': {'width': 4.0, 'height': 3.0},
        'floor': {'color': [196, 190, 178], 'texture': 0.04}, 'obstacles': obstacles,
        'robots': [{'id': 'ugv0', 'marker_id': 0, 'start': [0.4, 0.4, 0.0], 'goal': [3.6, 2.6]}]})


def frame(world: World, poses: dict[str, tuple[float, float, float]],
          seed: int) -> tuple[np.ndarray, RenderConfig]:
    """A camera frame of ``world`` (noise 4, JPEG q65) and its render config."""
    cfg = RenderConfig(width_px=320, height_px=round(320 * world.height / world.width),
                       noise_std=4.0, seed=seed)
    return jpeg_roundtrip(render_overhead(world, poses, config=cfg), 65), cfg


def disc_figures(world: World, radius: float, seed: int) -> tuple[float, float, float, float]:
    """(covered share, worst miss [cm], overshoot p95 [cm], overshoot max [cm]) at the start."""
    robot = world.robots[0]
    img, cfg = frame(world, {robot.id: robot.start}, seed)
    res = world.width / cfg.width_px
    truth = obstacle_mask(world, cfg)
    config = DiscMapConfig(templates=TemplateConfig(safety_radius=radius))
    discs = template_frame(img, res, marker_id=robot.marker_id, config=config).edge_map
    if not truth.any():
        return 1.0, 0.0, 0.0, 0.0
    to_discs = cv2.distanceTransform((~discs).astype(np.uint8), cv2.DIST_L2, 5) * res
    to_truth = cv2.distanceTransform((~truth).astype(np.uint8), cv2.DIST_L2, 5) * res
    over = to_truth[discs & ~truth]
    return (float((discs & truth).sum() / truth.sum()), float(to_discs[truth].max() * 100),
            float(np.percentile(over, 95) * 100) if len(over) else 0.0,
            float(over.max() * 100) if len(over) else 0.0)


def pose_errors(world: World, seed: int) -> tuple[list[float], list[float], int, float]:
    """Position [cm] and heading [deg] errors of ``locate_ugv`` at random free poses.

    :returns: the errors, the misses, and the mean time of one call [ms].
    """
    rng = np.random.default_rng(seed)
    robot = world.robots[0]
    pos, head, misses, took = [], [], 0, 0.0
    probe = RenderConfig(width_px=320, height_px=round(320 * world.height / world.width))
    near = cv2.dilate(obstacle_mask(world, probe).astype(np.uint8), np.ones((5, 5))) > 0
    for k in range(POSES_PER_WORLD):
        while True:
            pose = (float(rng.uniform(0.2, world.width - 0.2)),
                    float(rng.uniform(0.2, world.height - 0.2)), float(rng.uniform(-3.1, 3.1)))
            body = robot_mask(world, {robot.id: pose}, config=probe)
            if not (body & near).any():
                break
        img, cfg = frame(world, {robot.id: pose}, seed * 100 + k)
        t0 = time.perf_counter()
        found = locate_ugv(img, world.width / cfg.width_px, marker_id=robot.marker_id)
        took += time.perf_counter() - t0
        if found is None:
            misses += 1
            continue
        pos.append(math.hypot(found[0] - pose[0], found[1] - pose[1]) * 100)
        head.append(math.degrees(abs(math.remainder(found[2] - pose[2], 2 * math.pi))))
    return pos, head, misses, took / POSES_PER_WORLD * 1e3


def main() -> None:
    """Print the disc table over r_safe, then the pose table."""
    worlds = [load_world(n) for n in PACKAGED] + [random_world(s) for s in range(RANDOM_WORLDS)]
    print('| r_safe [m] | worlds | covered (min / mean) | worst miss [cm] | overshoot p95 '
          '(max) [cm] |')
    print('|---|---|---|---|---|')
    for radius in RADII:
        for label, group in (('packaged', worlds[:len(PACKAGED)]),
                             ('random', worlds[len(PACKAGED):])):
            figs = np.array([disc_figures(w, radius, seed=i) for i, w in enumerate(group)])
            print(f'| {radius} | {label} | {figs[:, 0].min():.4f} / {figs[:, 0].mean():.4f} | '
                  f'{figs[:, 1].max():.1f} | {figs[:, 2].max():.1f} ({figs[:, 3].max():.1f}) |')
    pos: list[float] = []
    head: list[float] = []
    misses, ms = 0, []
    for i, w in enumerate(worlds):
        p, h, m, t = pose_errors(w, seed=i)
        pos += p
        head += h
        misses += m
        ms.append(t)
    n = len(worlds) * POSES_PER_WORLD
    print(f'\nlocate_ugv over {n} random poses: position {np.sqrt(np.mean(np.square(pos))):.2f} '
          f'cm RMS (max {max(pos):.2f}), heading {np.sqrt(np.mean(np.square(head))):.2f} deg '
          f'RMS (max {max(head):.1f}), {misses} missed, {np.mean(ms):.1f} ms per call')


if __name__ == '__main__':
    main()
