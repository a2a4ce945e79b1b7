"""Uplink bytes per second: raw frames, JPEG frames, or the edge map and pose (Sec. VII).

For each world (the packaged ones and random ones of the bench's seeds) the robots are
placed at their starts and at random free poses; each frame is rendered as the sim camera
renders it (320 px wide, the camera's JPEG quality, sensor noise 0 and 4), then: ``raw`` is
the bgr8 Image's CDR size and ``jpeg`` the CompressedImage's (each UGV's uplink carries
every frame); ``edges`` is what an edge-only uplink sends per UGV: its edge map
(perception's, on the raw frame: no JPEG artefacts) as a 1-bit PNG or as deflated run
lengths in a CompressedImage, plus its PoseStamped. Sizes are serialised CDR bytes (what a
relay or a Zenoh link carries), times the 5 Hz camera rate.
"""

from __future__ import annotations

import argparse
import statistics
from collections import defaultdict

import numpy as np
from geometry_msgs.msg import PoseStamped
from ispace_camera.render import RenderConfig, render_overhead, resolution_of
from ispace_common.conversions import array_to_image
from ispace_common.edge_codec import encode_edges_png, encode_edges_rle
from ispace_common.image_codec import encode_jpeg
from ispace_perception.edge_map import EdgeMapConfig, process_frame
from ispace_sim.world import WORLD_NAMES, World, load_world, parse_world
from rclpy.serialization import serialize_message
from sensor_msgs.msg import CompressedImage

RATE = 5.0  # [Hz] the camera's default
JPEG_QUALITY = 65  # the camera node's default jpeg_quality
POSES_PER_WORLD = 6


def _free_poses(world: World, rng: np.random.Generator, n: int) -> list[dict[str, tuple]]:
    """The start poses, then ``n - 1`` sets of random poses clear of obstacles and walls."""
    config = RenderConfig()
    from ispace_camera.render import obstacle_mask

    blocked = obstacle_mask(world, config)
    res = resolution_of(world, config)
    out = [{r.id: r.start for r in world.robots}]
    while len(out) < n:
        poses = {}
        for r in world.robots:
            for _ in range(200):
                x = rng.uniform(0.3, world.width - 0.3)
                y = rng.uniform(0.3, world.height - 0.3)
                u, v = int(x / res), int((world.height - y) / res)
                if not blocked[max(0, v - 12):v + 12, max(0, u - 12):u + 12].any():
                    break
            poses[r.id] = (x, y, rng.uniform(-np.pi, np.pi))
        out.append(poses)
    return out


def _random_world(seed: int) -> World:
    """A 4 m x 3 m floor with 2 to 6 random rectangles and circles and 1 to 3 robots."""
    rng = np.random.default_rng(seed)
    obstacles: list[dict[str, object]] = []
    for _ in range(int(rng.integers(2, 7))):
        x, y = float(rng.uniform(0.6, 3.4)), float(rng.uniform(0.6, 2.4))
        if rng.random() < 0.5:
            obstacles.append({'type': 'circle', 'center': [x, y], 'color': 'blue',
                              'radius': float(rng.uniform(0.08, 0.3))})
        else:
            w, h = float(rng.uniform(0.1, 0.8)), float(rng.uniform(0.1, 0.8))
            obstacles.append({'type': 'rectangle', 'color': 'red', 'center': [x, y],
                              'size': [w, h], 'yaw': float(rng.uniform(0, np.pi))})
    robots = [{'id': f'ugv{k}', 'marker_id': k, 'start': [0.3 + 1.2 * k, 0.3, 0.0],
               'goal': [3.5, 2.5 - 0.6 * k]} for k in range(int(rng.integers(1, 4)))]
    return parse_world({'workspace': {'width': 4.0, 'height': 3.0}, 'obstacles': obstacles,
                        'robots': robots}, default_name=f'random{seed}')


def _compressed(data: bytes, fmt: str) -> int:
    msg = CompressedImage(format=fmt)
    msg.header.frame_id = 'map'
    msg.data = data
    return len(serialize_message(msg))


def measure(world: World, rng: np.random.Generator, noise: float) -> dict[str, list[int]]:
    """The bytes of each uplink kind: per frame (raw, jpeg), per frame and UGV (edges)."""
    sizes: dict[str, list[int]] = defaultdict(list)
    config = RenderConfig(noise_std=noise)
    res = resolution_of(world, config)
    pose = len(serialize_message(PoseStamped()))
    for poses in _free_poses(world, rng, POSES_PER_WORLD):
        bgr = render_overhead(world, poses, config=config, rng=rng)
        sizes['raw'].append(len(serialize_message(array_to_image(bgr, 'bgr8'))))
        sizes['jpeg'].append(_compressed(encode_jpeg(bgr, JPEG_QUALITY), 'jpeg'))
        for r in world.robots:  # each UGV's NC has an uplink of its own
            result = process_frame(bgr, res, marker_id=r.marker_id, config=EdgeMapConfig())
            sizes['edges_png'].append(
                _compressed(encode_edges_png(result.edge_map), 'png') + pose)
            sizes['edges_rle'].append(
                _compressed(encode_edges_rle(result.edge_map), 'edges/rle') + pose)
    return sizes


def main() -> None:
    """Print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--random', type=int, default=6, help='random worlds (seeds 0..N-1)')
    args = parser.parse_args()
    worlds = [load_world(n) for n in WORLD_NAMES] + [_random_world(s) for s in range(args.random)]
    print(f'| worlds | noise | raw [KB/s] | JPEG q{JPEG_QUALITY} [KB/s] | edge map PNG + pose '
          '[KB/s] | edge map RLE + pose [KB/s] | JPEG / edges (PNG) |')
    print('|---|---|---|---|---|---|---|')
    for noise in (0.0, 4.0):
        rng = np.random.default_rng(17)
        all_sizes: dict[str, list[int]] = defaultdict(list)
        for world in worlds:
            for kind, values in measure(world, rng, noise).items():
                all_sizes[kind] += values
        kb = {k: RATE * statistics.mean(v) / 1000 for k, v in all_sizes.items()}
        print(f"| {len(worlds)} ({len(all_sizes['raw'])} frames) | {noise:g} | {kb['raw']:.0f} | "
              f"{kb['jpeg']:.1f} | {kb['edges_png']:.2f} | {kb['edges_rle']:.2f} | "
              f"{kb['jpeg'] / kb['edges_png']:.0f}x |", flush=True)


if __name__ == '__main__':
    main()
