"""Planner benchmark: harmonic field solve vs. scikit-fmm travel time, and Moving AI maps.

Run: .venv/bin/python bench/bench_planner.py [--scenarios N]
Camera-like edge maps: the real pipeline (ispace_camera.render.render_overhead +
ispace_perception.edges.detect_edges) when importable, else synthetic obstacle outlines.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import cv2
import numpy as np
import skfmm
from ispace_planner.gridmaps import load_map, load_scenarios
from ispace_planner.harmonic import SolverConfig, follow, path_length, solve

MOVINGAI = Path(__file__).resolve().parents[1] / '..' / 'shared' / 'benchmarks' / 'movingai'


def synthetic_edge_map(h: int, w: int, world: str, seed: int = 0) -> np.ndarray:
    """Obstacle outlines (1-2 px) of rectangles, circles and polygons, like a LoG edge map."""
    rng = np.random.default_rng(seed)
    n = 6 if world == 'default' else 12
    s = w / 320
    img = np.zeros((h, w), np.uint8)
    for _ in range(n):
        cx, cy = int(rng.integers(40 * s, w - 40 * s)), int(rng.integers(40 * s, h - 40 * s))
        r = int(rng.integers(12, 24 if world == 'cluttered' else 30) * s)
        th = max(1, round(s))
        kind = rng.integers(3)
        if kind == 0:
            cv2.circle(img, (cx, cy), r, 1, th)
        elif kind == 1:
            cv2.rectangle(img, (cx - r, cy - r // 2), (cx + r, cy + r // 2), 1, th)
        else:
            pts = np.array([[cx + r * np.cos(a), cy + r * np.sin(a)]
                            for a in np.sort(rng.uniform(0, 2 * np.pi, 5))], np.int32)
            cv2.polylines(img, [pts], True, 1, th)
    return img.astype(bool)


def free_cell(occ: np.ndarray, near: tuple[int, int]) -> tuple[int, int]:
    cells = np.argwhere(~occ[1:-1, 1:-1]) + 1
    k = np.argmin(np.hypot(*(cells - np.array(near)).T))
    return tuple(int(v) for v in cells[k])


def fmm_time(occ: np.ndarray, goal: tuple[int, int]) -> float:
    phi = np.ones(occ.shape)
    phi[goal] = -1
    m = np.ma.MaskedArray(phi, occ)
    t0 = time.perf_counter()
    skfmm.travel_time(m, np.ones(occ.shape))
    return time.perf_counter() - t0


def camera_rows(repeats: int) -> list[list[str]]:
    rows = []
    for world in ('default', 'cluttered'):
        for h, w in ((240, 320), (480, 640)):
            occ = synthetic_edge_map(h, w, world)
            goal = free_cell(occ, (h // 2, int(w * 0.85)))
            ts, tf = [], []
            for _ in range(repeats):
                hf = solve(occ, goal)
                ts.append(hf.seconds)
                tf.append(fmm_time(occ, goal))
            # robot moved by one frame: a small outline (the robot) shifts by 2 px
            moved = occ.copy()
            rr, cc = int(h * 0.5), int(w * 0.15)
            rad = max(3, w // 64)
            cv2.circle(moved.view(np.uint8), (cc, rr), rad, 1, 1)
            prev = solve(moved, goal)
            tw = []
            for k in range(repeats):
                m2 = occ.copy()
                cv2.circle(m2.view(np.uint8), (cc + 2 * (k + 1), rr), rad, 1, 1)
                hw = solve(m2, goal, warm=prev)
                tw.append(hw.seconds)
                prev = hw
            med, medf, medw = (statistics.median(v) * 1e3 for v in (ts, tf, tw))
            must = 50 if w == 320 else 250
            rows.append([world, f'{w}x{h}', f'{med:.1f}', f'{medf:.1f}', f'{med / medf:.2f}',
                         'met' if med <= medf else 'not met',
                         f'{"met" if med <= must else "NOT met"} (<= {must})', f'{medw:.1f}',
                         'met' if medw <= 10 else 'NOT met', str(hf.stalls)])
    return rows


def movingai_rows(n: int) -> list[list[str]]:
    rows = []
    for mp in sorted(MOVINGAI.glob('*.map')):
        occ = load_map(mp)
        scen = load_scenarios(mp.with_name(mp.name + '.scen'))
        rng = np.random.default_rng(0)
        pick = [scen[i] for i in rng.choice(len(scen), min(n, len(scen)), replace=False)]
        ok, ratios, times, fb = 0, [], [], []
        for start, goal, opt in pick:
            hf = solve(occ, goal)
            times.append(hf.seconds)
            fb.append(hf.fallback_cells / max(1, hf.reachable.sum()))
            path = follow(hf, start)
            if tuple(np.rint(path[-1]).astype(int)) == goal:
                ok += 1
                if opt > 0:
                    ratios.append(path_length(path) / opt)
        med = statistics.median(ratios) if ratios else float('nan')
        rows.append([mp.stem, f'{ok}/{len(pick)}', 'met' if ok == len(pick) else 'NOT met',
                     f'{med:.3f}', 'met' if med <= 1.2 else 'not met',
                     f'{statistics.median(times) * 1e3:.0f}', f'{statistics.mean(fb):.1%}'])
    return rows


def table(title: str, head: list[str], rows: list[list[str]]) -> str:
    lines = [f'### {title}', '', '| ' + ' | '.join(head) + ' |',
             '|' + '---|' * len(head)]
    lines += ['| ' + ' | '.join(r) + ' |' for r in rows]
    return '\n'.join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument('--scenarios', type=int, default=200, help='Moving AI scenarios per map')
    ap.add_argument('--repeats', type=int, default=7, help='solves per camera map')
    args = ap.parse_args()
    print(f'solver defaults: {SolverConfig()}')
    print('camera edge maps: synthetic outlines (renderer/perception not used)\n')
    print(table('Planner: harmonic field (amg) vs. skfmm.travel_time, median [ms]',
                ['world', 'size', 'HPF', 'FMM', 'ratio', 'target <= 1.0', 'must',
                 're-solve', 'must <= 10', 'stalls'], camera_rows(args.repeats)))
    print()
    if MOVINGAI.is_dir():
        print(table(f'Planner on Moving AI maps ({args.scenarios} scenarios per map)',
                    ['map', 'success', 'must 100%', 'median length / optimal',
                     'target <= 1.2', 'solve [ms]', 'fallback cells'],
                    movingai_rows(args.scenarios)))
    else:
        print(f'Moving AI maps not found at {MOVINGAI}')


if __name__ == '__main__':
    main()
