"""Simulator speed and camera render time.

Targets: sim seconds per wall second at a 5 ms step >= 50 with one robot and >= 10 with
five; render time per frame <= 5 ms at 320 x 240 and <= 20 ms at 640 x 480.
"""

from __future__ import annotations

import dataclasses
import statistics
import time

from ispace_camera.render import RenderConfig, render_overhead
from ispace_sim.physics import Simulation
from ispace_sim.world import RobotSpec, load_world


def sim_speed(n_robots: int, sim_seconds: float = 20.0) -> float:
    """Sim seconds per wall second of the pure simulation, commands every step."""
    world = load_world('cluttered')
    starts = [(0.35, 0.35), (0.35, 1.35), (0.35, 2.35), (2.0, 2.8), (3.7, 0.3)]
    robots = tuple(RobotSpec(id=f'ugv{i}', marker_id=i, start=(*starts[i], 0.0))
                   for i in range(n_robots))
    sim = Simulation(dataclasses.replace(world, robots=robots))
    steps = round(sim_seconds / sim.config.time_step)
    t0 = time.perf_counter()
    for k in range(steps):
        for rid in sim.robots:
            sim.set_command(rid, v=0.3, omega=0.5 if (k // 400) % 2 else -0.5)
        sim.step()
    return sim_seconds / (time.perf_counter() - t0)


def render_ms(width: int, height: int, *, repeats: int = 200) -> float:
    """Median render time [ms] of a full frame with lighting effects and noise."""
    world = load_world('cluttered')
    cfg = RenderConfig(width_px=width, height_px=height, gain=1.2, gamma=0.8, gradient=0.3,
                       noise_std=3.0)
    poses = {'ugv0': world.robots[0].start}
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        render_overhead(world, poses, config=cfg)
        times.append((time.perf_counter() - t0) * 1e3)
    return statistics.median(times)


def main() -> None:
    """Print the simulator and renderer table."""
    rows = [
        ('sim speed, 1 robot [sim s / wall s]', sim_speed(1), '>= 50', lambda x: x >= 50),
        ('sim speed, 5 robots [sim s / wall s]', sim_speed(5), '>= 10', lambda x: x >= 10),
        ('render 320x240 [ms, median]', render_ms(320, 240), '<= 5', lambda x: x <= 5),
        ('render 640x480 [ms, median]', render_ms(640, 480), '<= 20', lambda x: x <= 20),
    ]
    print('| measure | value | target | met |')
    print('|---|---|---|---|')
    for name, value, target, ok in rows:
        print(f'| {name} | {value:.2f} | {target} | {"yes" if ok(value) else "NO"} |')


if __name__ == '__main__':
    main()
