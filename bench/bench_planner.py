"""Planner benchmark: harmonic field solve vs. scikit-fmm travel time, and Moving AI maps.

Run: .venv/bin/python bench/bench_planner.py [--scenarios N] [--repeats N] [--replay-seconds S]
[--bags DIR ...]
Every map is the configuration space the planner solves (``configuration_space``: edges
grown by the robot's body radius plus CLEARANCE_MARGIN, its footprint at its pose freed),
and skfmm runs on the same grid. Re-solves are warm (the full solve's field as ``warm``):
on the frame with the robot moved by STEP (the issue's measure), and on the map with 2 free
cells next to an edge made edges nearest the robot's start and nearest the goal (a genuine
small change at each end of the field).
Camera edge maps are the real pipeline: render_overhead -> JPEG (quality 65) ->
ispace_perception.edge_map.process_frame, cells >= 50 occupied (bottom row first); the goal
is the world's robots[0].goal. Numba kernels are compiled (or loaded) before timing.
The replayed sequences are the edge maps and poses of a lockstep run recorded in-process
(``ispace_bringup.system.run`` with ``record``), or of ``--bags``, solved in order as the
node solves them (byte-identical maps skipped, warm from the last field).
"""

from __future__ import annotations

import argparse
import shutil
import statistics
import tempfile
import time
from collections import Counter
from pathlib import Path

import numpy as np
import skfmm
from ispace_camera.render import RenderConfig, render_overhead
from ispace_common.geometry import nearest_cell
from ispace_common.image_codec import jpeg_roundtrip
from ispace_perception.edge_map import process_frame
from ispace_planner.configuration_space import configuration_space
from ispace_planner.gridmaps import load_map, load_scenarios
from ispace_planner.harmonic import SolverConfig, follow, path_length, solve, warm_up
from ispace_sim.world import load_world
from scipy import ndimage

MOVINGAI = Path(__file__).resolve().parents[1] / '..' / 'shared' / 'benchmarks' / 'movingai'
STEP = 0.08  # [m] robot motion between the two frames of the re-solve
CLEARANCE_MARGIN = 0.01  # [m] the planner node's default clearance_margin
WORLDS = ('default', 'barrier', 'cluttered', 'corridor', 'empty')
REPLAYED = ('default', 'cluttered', 'corridor')
MOVINGAI_CONFIG = SolverConfig(max_rescales=128)


def camera_map(world_name: str, shape: tuple[int, int], *, advance: float = 0.0
               ) -> tuple[np.ndarray, tuple[int, int]]:
    """The configuration space (bottom row first) of one camera frame of ``shape``, goal cell.

    :param advance: [m] how far the robot has moved along its heading from its start.
    """
    h, w = shape
    world = load_world(world_name)
    robot = world.robots[0]
    x, y, th = robot.start
    pose = (x + advance * np.cos(th), y + advance * np.sin(th), th)
    img = jpeg_roundtrip(render_overhead(world, {robot.id: pose},
                                         config=RenderConfig(width_px=w, height_px=h)), 65)
    res = world.width / w
    edges = process_frame(img, res, marker_id=0).cells >= 50
    occ = configuration_space(edges, growth=(robot.body_radius + CLEARANCE_MARGIN) / res,
                              robot=(pose[1] / res - 0.5, pose[0] / res - 0.5),
                              footprint=robot.body_radius / res)
    goal = nearest_cell(robot.goal[0], robot.goal[1], res)
    occ[goal] = False
    return occ, goal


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
    for world in WORLDS:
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
        rows.append([world, f'{w}x{h}', str(int(hf.reachable.sum())), f'{med:.1f}',
                     f'{medf:.1f}', f'{med / medf:.2f}',
                     'met' if med <= medf else 'not met',
                     f'{"met" if med <= must else "NOT met"} (<= {must})', str(changed),
                     f'{medw:.1f}', 'met' if medw <= 10 else 'NOT met',
                     f'{medr:.1f}', f'{medg:.1f}',
                     f'{hf.iterations}/{hf.rescales}', str(hf.fallback_cells),
                     str(hf.stalls)])
    return rows


def movingai_rows(n: int) -> list[list[str]]:
    """Success, path length, solve time and harmonic share with ``MOVINGAI_CONFIG``.

    The harmonic share is the reachable cells solved to the Laplace tolerance (not on the
    breadth-first fallback), averaged over the scenarios; its worst scenario too.
    """
    rows: list[list[str]] = []
    if n <= 0:
        return rows
    cfg = MOVINGAI_CONFIG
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
        med = statistics.median(ratios) if ratios else float('nan')
        share = 1.0 - statistics.mean(fb)
        rows.append([mp.stem, f'{ok}/{len(pick)}', 'met' if ok == len(pick) else 'NOT met',
                     f'{med:.3f}', 'met' if med <= 1.1 else 'not met',
                     f'{statistics.median(times) * 1e3:.0f}', f'{max(times) * 1e3:.0f}',
                     f'{share:.2%}', f'{1.0 - max(fb):.2%}',
                     'met' if share >= 0.99 and max(times) <= 2.0 else 'not met'])
    return rows


def record(world: str, folder: Path, seconds: float) -> Path:
    """Record a lockstep run of ``world`` (``seconds`` of sim time) into a bag in ``folder``."""
    from ispace_bringup.config import RunConfig
    from ispace_bringup.system import run

    bag = folder / f'bag_{world}'
    run(RunConfig(world=world, out=folder / f'run_{world}', overwrite=True, record=bag,
                  time_limit=seconds), log=lambda _: None)
    return bag


def replay(bag: Path, ns: str = '/ugv0') -> list[tuple[np.ndarray, tuple[int, int]]]:
    """The distinct configuration spaces of a bag's edge maps, in order, with the goal cell.

    As the planner node makes them: edges >= 50 grown by its default body radius plus
    margin, the footprint around the newest pose freed; byte-identical maps are dropped.
    """
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    topics = (f'{ns}/edge_map', f'{ns}/ugv_pose', f'{ns}/goal_pose')
    radius = load_world('default').robots[0].body_radius
    out, goal_xy, robot, last = [], None, None, None
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        conns = [c for c in reader.connections if c.topic in topics]
        for conn, _, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            if conn.topic == topics[2]:
                goal_xy = (msg.pose.position.x, msg.pose.position.y)
            elif conn.topic == topics[1]:
                robot = (msg.pose.position.x, msg.pose.position.y)
            elif goal_xy is not None:
                data = np.asarray(msg.data, dtype=np.int8)
                if last is not None and np.array_equal(data, last):
                    continue
                last = data
                res = msg.info.resolution
                edges = data.reshape(msg.info.height, msg.info.width) >= 50
                occ = configuration_space(
                    edges, growth=(radius + CLEARANCE_MARGIN) / res, footprint=radius / res,
                    robot=None if robot is None else (robot[1] / res - 0.5,
                                                      robot[0] / res - 0.5))
                out.append((occ, nearest_cell(goal_xy[0], goal_xy[1], res)))
    return out


def replay_rows(bags: dict[str, Path]) -> list[list[str]]:
    """Per replayed sequence: how each map was solved, incremental share, times, fallback."""
    rows = []
    for name, bag in bags.items():
        field, kinds, times = None, Counter(), {'inc': [], 'full': []}
        fallback = 0
        for occ, goal in replay(bag):
            if occ[goal]:
                continue  # the node refuses such a goal
            warm = field if field is not None and field.goal == goal else None
            field = solve(occ, goal, warm=warm)
            kinds[field.kind] += 1
            times['inc' if field.kind in ('unchanged', 'corrected') else 'full'].append(
                field.seconds * 1e3)
            fallback = max(fallback, field.fallback_cells)
        n = sum(kinds.values())
        share = (kinds['unchanged'] + kinds['corrected']) / max(1, n)
        every = times['inc'] + times['full']
        rows.append([name, str(n), str(kinds['unchanged']), str(kinds['corrected']),
                     str(kinds['full']), f'{share:.2f}', 'met' if share >= 0.9 else 'not met',
                     _med(times['inc']), _med(times['full']), _med(every),
                     f'{np.percentile(every, 90):.1f}' if every else '-', str(fallback)])
    return rows


def _med(values: list[float]) -> str:
    """The median to 0.1, or '-' for none."""
    return f'{statistics.median(values):.1f}' if values else '-'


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
    ap.add_argument('--replay-seconds', type=float, default=20.0,
                    help='sim time of each recorded run replayed (0: no replay)')
    ap.add_argument('--bags', type=Path, nargs='*', default=[],
                    help='replay these bags (their folder names) instead of recording')
    args = ap.parse_args()
    t0 = time.perf_counter()
    warm_up()
    print(f'solver defaults: {SolverConfig()}')
    print(f'numba kernels compiled or loaded in {time.perf_counter() - t0:.1f} s (not timed)\n')
    print(table('Planner: harmonic field (mg) vs. skfmm.travel_time on camera edge maps, '
                'median [ms]',
                ['world', 'size', 'reachable', 'HPF', 'FMM', 'ratio', 'target <= 1.0', 'must',
                 'cells changed', 're-solve', 'must <= 10', '2 cells at robot',
                 '2 cells at goal', 'CG it / rescales',
                 'fallback cells', 'stalls'], rows=camera_rows(args.repeats)))
    print()
    if args.bags or args.replay_seconds > 0:
        tmp = Path(tempfile.mkdtemp(prefix='bench_planner_'))
        try:
            bags = ({b.name: b for b in args.bags} if args.bags else
                    {w: record(w, tmp, args.replay_seconds) for w in REPLAYED})
            print(table('Planner on replayed loop sequences (solved as the node does), '
                        'times [ms]',
                        ['sequence', 'maps solved', 'unchanged', 'corrected', 'full',
                         'incremental share', 'target >= 0.9', 'incremental median',
                         'full median', 'all median', 'all p90', 'most fallback cells'],
                        rows=replay_rows(bags)))
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
        print()
    if MOVINGAI.is_dir():
        print(table(f'Planner on Moving AI maps ({args.scenarios} scenarios per map, '
                    f'max_rescales={MOVINGAI_CONFIG.max_rescales})',
                    ['map', 'success', 'must 100%', 'median length / optimal',
                     'target <= 1.1', 'solve median [ms]', 'solve max [ms]',
                     'harmonic share', 'worst scenario', 'target >= 99% in <= 2 s'],
                    rows=movingai_rows(args.scenarios)))
    else:
        print(f'Moving AI maps not found at {MOVINGAI}')


if __name__ == '__main__':
    main()
