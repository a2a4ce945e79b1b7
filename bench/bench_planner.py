"""Planner benchmark: harmonic field solve vs. scikit-fmm travel time, and Moving AI maps.

Run: .venv/bin/python bench/bench_planner.py [--scenarios N] [--repeats N]
Re-solves are warm (the full solve's field as ``warm``): on the frame with the robot
moved by STEP (the issue's measure), and on the map with 2 free cells next to an edge made
edges nearest the robot's start and nearest the goal (a genuine small change at each
end of the field).
Camera edge maps are the real pipeline: render_overhead -> JPEG (quality 65) ->
ispace_perception.edge_map.process_frame, cells >= 50 occupied (bottom row first); the goal
is the world's robots[0].goal. Numba kernels are compiled (or loaded) before timing.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import numpy as np
import skfmm
from ispace_camera.render import RenderConfig, render_overhead
from ispace_common.geometry import nearest_cell
from ispace_common.image_codec import jpeg_roundtrip
from ispace_perception.edge_map import process_frame
from ispace_planner.gridmaps import load_map, load_scenarios
from ispace_planner.harmonic import SolverConfig, follow, path_length, solve, warm_up
from ispace_sim.world import load_world
from scipy import ndimage

MOVINGAI = Path(__file__).resolve().parents[1] / '..' / 'shared' / 'benchmarks' / 'movingai'
STEP = 0.08  # [m] robot motion between the two frames of the re-solve


def camera_map(world_name: str, shape: tuple[int, int], *, advance: float = 0.0
               ) -> tuple[np.ndarray, tuple[int, int]]:
    """The occupied grid (bottom row first) of one camera frame of ``shape`` and the goal cell.

    :param advance: [m] how far the robot has moved along its heading from its start.
    """
    h, w = shape
    world = load_world(world_name)
    robot = world.robots[0]
    x, y, th = robot.start
    pose = (x + advance * np.cos(th), y + advance * np.sin(th), th)
    img = jpeg_roundtrip(render_overhead(world, {robot.id: pose},
                                         config=RenderConfig(width_px=w, height_px=h)), 65)
    occ = process_frame(img, world.width / w, marker_id=0).cells >= 50
    return occ, nearest_cell(robot.goal[0], robot.goal[1], world.width / w)


def flicker(occ: np.ndarray, near: tuple[int, int]) -> np.ndarray:
    """``occ`` with the 2 free cells next to an edge that are nearest ``near`` made edges.

    That is what JPEG noise does to an edge map between two frames.
    """
    free = ~occ
    edge_next = free & ndimage.binary_dilation(occ, ndimage.generate_binary_structure(2, 1))
    edge_next[:2, :] = edge_next[-2:, :] = False
    edge_next[:, :2] = edge_next[:, -2:] = False
    cells = np.argwhere(edge_next)
    pick = cells[np.argsort(np.hypot(*(cells - np.array(near)).T))[:2]]
    out = occ.copy()
    out[tuple(pick.T)] = True
    return out


def robot_cell(world_name: str, w: int) -> tuple[int, int]:
    """The start cell of the world's first robot on a ``w`` cells wide grid."""
    world = load_world(world_name)
    x, y, _ = world.robots[0].start
    return nearest_cell(x, y, world.width / w)


def fmm_time(occ: np.ndarray, goal: tuple[int, int]) -> float:
    """Seconds of one scikit-fmm travel time solve from ``goal``."""
    phi = np.ones(occ.shape)
    phi[goal] = -1
    m = np.ma.MaskedArray(phi, occ)
    t0 = time.perf_counter()
    skfmm.travel_time(m, np.ones(occ.shape))
    return time.perf_counter() - t0


def camera_rows(repeats: int) -> list[list[str]]:
    """One row per world and size.

    The repeats go round all maps and measures in turn, so that a slow spell of this shared
    machine lands on every row alike, not on one.
    """
    cases = []
    for world in ('default', 'cluttered'):
        for h, w in ((240, 320), (480, 640)):
            occ, goal = camera_map(world, (h, w))
            moved, _ = camera_map(world, (h, w), advance=STEP)
            hf = solve(occ, goal)
            maps = {'moved': moved, 'robot': flicker(occ, robot_cell(world, w)),
                    'goal': flicker(occ, goal)}
            cases.append((world, w, h, occ, goal, hf, maps, {k: [] for k in
                          ('full', 'fmm', 'moved', 'robot', 'goal')}))
    for _ in range(repeats):
        for _, _, _, occ, goal, hf, maps, times in cases:
            times['full'].append(solve(occ, goal).seconds)
            times['fmm'].append(fmm_time(occ, goal))
            for name, m in maps.items():  # warm re-solves from the full solve's field
                times[name].append(solve(m, goal, warm=hf).seconds)
    rows = []
    for world, w, h, occ, _, hf, maps, times in cases:
        med, medf, medw, medr, medg = (statistics.median(times[k]) * 1e3 for k in
                                       ('full', 'fmm', 'moved', 'robot', 'goal'))
        changed = int(np.count_nonzero(maps['moved'] != occ))
        must = 50 if w == 320 else 250
        rows.append([world, f'{w}x{h}', f'{med:.1f}', f'{medf:.1f}', f'{med / medf:.2f}',
                     'met' if med <= medf else 'not met',
                     f'{"met" if med <= must else "NOT met"} (<= {must})', str(changed),
                     f'{medw:.1f}', 'met' if medw <= 10 else 'NOT met',
                     f'{medr:.1f}', f'{medg:.1f}',
                     f'{hf.iterations}/{hf.rescales}', str(hf.fallback_cells),
                     str(hf.stalls)])
    return rows


def movingai_rows(n: int) -> list[list[str]]:
    """Success and path length with ``max_rescales=0``, and the default solver's time.

    Without rescaled re-solves the descent ordering below the solve's floor is under test;
    the default solver is timed on the first 3 scenarios.
    """
    rows = []
    cfg = SolverConfig(max_rescales=0)
    for mp in sorted(MOVINGAI.glob('*.map')):
        occ = load_map(mp)
        scen = load_scenarios(mp.with_name(mp.name + '.scen'))
        rng = np.random.default_rng(0)
        pick = [scen[i] for i in rng.choice(len(scen), min(n, len(scen)), replace=False)]
        ok, ratios, times, fb = 0, [], [], []
        for start, goal, opt in pick:
            hf = solve(occ, goal, config=cfg)
            times.append(hf.seconds)
            fb.append(hf.fallback_cells / max(1, hf.reachable.sum()))
            path = follow(hf, start)
            if tuple(np.rint(path[-1]).astype(int)) == goal:
                ok += 1
                if opt > 0:
                    ratios.append(path_length(path) / opt)
        full = [solve(occ, g).seconds for _, g, _ in pick[:3]]
        med = statistics.median(ratios) if ratios else float('nan')
        rows.append([mp.stem, f'{ok}/{len(pick)}', 'met' if ok == len(pick) else 'NOT met',
                     f'{med:.3f}', 'met' if med <= 1.2 else 'not met',
                     f'{statistics.median(times) * 1e3:.0f}',
                     f'{statistics.median(full) * 1e3:.0f}', f'{statistics.mean(fb):.1%}'])
    return rows


def table(title: str, head: list[str], *, rows: list[list[str]]) -> str:
    """A Markdown table under a ``###`` title."""
    lines = [f'### {title}', '', '| ' + ' | '.join(head) + ' |',
             '|' + '---|' * len(head)]
    lines += ['| ' + ' | '.join(r) + ' |' for r in rows]
    return '\n'.join(lines)


def main() -> None:
    """Print the camera-map and Moving AI tables."""
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument('--scenarios', type=int, default=200, help='Moving AI scenarios per map')
    ap.add_argument('--repeats', type=int, default=9, help='solves per camera map')
    args = ap.parse_args()
    t0 = time.perf_counter()
    warm_up()
    print(f'solver defaults: {SolverConfig()}')
    print(f'numba kernels compiled or loaded in {time.perf_counter() - t0:.1f} s (not timed)\n')
    print(table('Planner: harmonic field (mg) vs. skfmm.travel_time on camera edge maps, '
                'median [ms]',
                ['world', 'size', 'HPF', 'FMM', 'ratio', 'target <= 1.0', 'must',
                 'cells changed', 're-solve', 'must <= 10', '2 cells at robot',
                 '2 cells at goal', 'CG it / rescales',
                 'fallback cells', 'stalls'], rows=camera_rows(args.repeats)))
    print()
    if MOVINGAI.is_dir():
        print(table(f'Planner on Moving AI maps ({args.scenarios} scenarios per map, '
                    'max_rescales=0)',
                    ['map', 'success', 'must 100%', 'median length / optimal',
                     'target <= 1.2', 'solve [ms]', 'default solve [ms]', 'fallback cells'],
                    rows=movingai_rows(args.scenarios)))
    else:
        print(f'Moving AI maps not found at {MOVINGAI}')


if __name__ == '__main__':
    main()
