"""Harmonic potential field planner, paper eqs. (7), (9), (10) (no ROS imports).

Eq. (7) is solved for ``u = 1 - phi``: u = 0 on occupied cells and on the array border,
u = 1 at the goal, discrete 5-point Laplace equation in every other free cell (4-connected
grid). The field is kept as ``log_u`` so that it stays exact where phi is 1 in floating
point (1 - phi decays by about exp(-pi / (w + 1)) per pixel down a corridor of width w).

``method='mg'`` (default): multigrid CG on u with rescaled re-solves of the deep cells and a
distance ordering of any cell still unresolved (``ispace_planner.full_solve``); a warm
re-solve after a small change corrects the previous field instead
(``ispace_planner.warm``), falling back to the full solve where the correction cannot meet
the tolerance. ``method='sor'``: the paper's successive over-relaxation on phi with a fixed
number of sweeps, for comparison (``ispace_planner.sor``): it leaves flat regions where the
field stalls.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np
from ispace_common.geometry import bilinear
from numpy.typing import NDArray

from ispace_planner.field import METHODS, HarmonicField, SolverConfig
from ispace_planner.full_solve import solve_full
from ispace_planner.kernels import grid_ops
from ispace_planner.kernels.stencil import OFFSETS
from ispace_planner.sor import solve_sor
from ispace_planner.warm import changed_cells, correct, recall, remember

__all__ = ['METHODS', 'HarmonicField', 'SolverConfig', 'follow', 'path_length', 'solve',
           'warm_up']

# warm_up's maze: 2-cell corridors, deep enough for rescaled re-solves and the relaxation
# of small regions
WARM_UP_MAZE = (
    '#############',
    '#.....#.....#',
    '#.....#.....#',
    '####..#..#..#',
    '#.....#..#..#',
    '#.....#..#..#',
    '#..####..#..#',
    '#..#.....#..#',
    '#..#.....#..#',
    '#..#######..#',
    '#...........#',
    '#...........#',
    '#############',
)


def _check_goal(occupied: NDArray[np.bool_], goal: tuple[int, int]) -> tuple[int, int]:
    """``goal`` as a pair of ints, refused outside the grid interior or on an obstacle."""
    h, w = occupied.shape
    r, c = int(goal[0]), int(goal[1])
    if not (0 < r < h - 1 and 0 < c < w - 1):
        raise ValueError(f'goal {goal} is outside the grid interior ({h} x {w}, border excluded)')
    if occupied[r, c]:
        raise ValueError(f'goal {goal} is on an occupied cell')
    return r, c


def solve(
    occupied: NDArray[np.bool_],
    goal: tuple[int, int],
    *,
    method: str | None = None,
    warm: HarmonicField | None = None,
    config: SolverConfig | None = None,
) -> HarmonicField:
    """The harmonic field of eq. (7) toward ``goal`` (row, col) around ``occupied`` cells.

    :param occupied: bool[H, W] in array axes; the array border counts as occupied.
    :param method: 'mg' or 'sor' (overrides ``config.method``; None keeps it).
    :param warm: a previous field on a similar map (at most ``config.warm_fraction`` of the
        cells changed): returned again for an unchanged map, else corrected (toward the
        same goal, when its check meets ``laplace_tolerance``), else its unchanged deep
        regions are reused by the full solve.
    :raises ValueError: goal outside the interior or on an occupied cell, unknown method.
    """
    t0 = time.perf_counter()
    occupied = np.ascontiguousarray(occupied, dtype=bool)
    cfg = config or SolverConfig()
    if method is not None and method != cfg.method:
        cfg = dataclasses.replace(cfg, method=method)
    goal = _check_goal(occupied, goal)
    reach = grid_ops.flood_fill(occupied, goal)
    if cfg.method == 'sor':
        out = solve_sor(occupied, goal, reach=reach, config=cfg)
    else:
        out = _solve_mg(occupied, goal, reach, cfg, warm)
    out.seconds = time.perf_counter() - t0
    return out


def _solve_mg(occupied: NDArray[np.bool_], goal: tuple[int, int], reach: NDArray[np.bool_],
              cfg: SolverConfig, warm: HarmonicField | None) -> HarmonicField:
    """An earlier field on this map, else the correction of ``warm``, else the full solve.

    The correction when it applies and meets the tolerance.
    """
    changed = changed_cells(warm, occupied, config=cfg)  # None: no usable previous field
    out = None
    if warm is not None and (changed is None or changed.any()):
        out = recall(warm, occupied, goal, config=cfg)
    if out is None and warm is not None and changed is not None:
        out = correct(occupied, goal, reach=reach, config=cfg, warm=warm, changed=changed)
    if out is None:
        out = solve_full(occupied, goal, reach=reach, config=cfg, warm=warm, changed=changed)
    remember(out, warm, config=cfg)
    return out


def follow(
    field: HarmonicField, start: tuple[float, float], *, max_steps: int | None = None
) -> NDArray[np.float64]:
    """The path of (row, col) points from ``start`` by eq. (10) unit steps along (vy, vx).

    The field is read bilinearly at the sub-cell point (as the controller reads it) and
    renormalised to one cell. A step is taken when it lands on a reachable cell whose
    potential key is strictly higher, or stays in its cell (at most twice in a row), and
    does not cut a blocked corner; otherwise the path moves to the highest 4-neighbour if
    that is strictly higher. It ends at the goal or where the field vanishes (no higher
    neighbour: a stall, or a start outside the goal's component).

    :param max_steps: most steps (default: three times the reachable cells, plus one).
    """
    key, reach = field.key, field.reachable
    h, w = key.shape
    goal = field.goal
    pos = np.array(start, dtype=float)
    path = [pos.copy()]
    cell = (int(np.rint(pos[0])), int(np.rint(pos[1])))
    if not (0 <= cell[0] < h and 0 <= cell[1] < w) or not reach[cell]:
        return np.array(path)
    limit = max_steps if max_steps is not None else 3 * int(reach.sum()) + 1
    same = 0  # steps in a row that stayed in one cell: bounded, so the walk must climb
    for _ in range(limit):
        if cell == goal:
            break
        d = np.array([bilinear(field.vy, *pos), bilinear(field.vx, *pos)])
        norm = float(np.hypot(*d))
        moved = False
        if norm > 0.05:
            cand = pos + d / norm
            cc = (int(np.rint(cand[0])), int(np.rint(cand[1])))
            stays = cc == cell and same < 2
            if (0 <= cc[0] < h and 0 <= cc[1] < w and reach[cc]
                    and (key[cc] > key[cell] or stays)):
                diagonal = cc[0] != cell[0] and cc[1] != cell[1]
                if not diagonal or reach[cell[0], cc[1]] or reach[cc[0], cell[1]]:
                    same = same + 1 if cc == cell else 0
                    pos, cell, moved = cand, cc, True
        if not moved:
            same = 0
            best, best_key = None, key[cell]
            for dr, dc in OFFSETS:
                n = (cell[0] + dr, cell[1] + dc)
                if 0 <= n[0] < h and 0 <= n[1] < w and reach[n] and key[n] > best_key:
                    best, best_key = n, key[n]
            if best is None:
                break
            pos, cell = np.array(best, dtype=float), best
        path.append(pos.copy())
    if cell == goal and not np.array_equal(path[-1], np.array(goal, dtype=float)):
        path.append(np.array(goal, dtype=float))
    return np.array(path)


def path_length(path: NDArray[np.float64]) -> float:
    """Length of a (row, col) polyline in cell units."""
    return float(np.hypot(*np.diff(path, axis=0).T).sum()) if len(path) > 1 else 0.0


def warm_up() -> None:
    """Compile (or load from numba's cache) every kernel the solver calls, as it calls them.

    It runs a full solve with rescaled re-solves and small-region relaxation (a maze), a
    sweep of the paper's SOR on it, one with a deep region too large to relax (a corridor),
    an unchanged re-solve, a correction re-solve (a change far from the goal) and one that
    falls back to the full solve (a change next to the goal), so every kernel is compiled for
    the argument types the solver passes. Without it the first small change on a fresh install
    would stop for seconds of compilation.
    """
    maze = np.array([[c == '#' for c in row] for row in WARM_UP_MAZE])
    solve(maze, (1, 1))
    solve(maze, (1, 1), method='sor', config=SolverConfig(sor_iterations=1))  # the paper's
    # a corridor whose deep part is too large to relax: re-solved by CG in a rescaled round
    solve(np.pad(np.zeros((3, 300), bool), 1, constant_values=True), (2, 1))
    open_map = np.zeros((24, 32), bool)
    goal = (12, 26)
    field = solve(open_map, goal)
    solve(open_map, goal, warm=field)
    far = open_map.copy()
    far[12, 3] = True
    solve(far, goal, warm=field)
    near = open_map.copy()
    near[12, 24] = True
    solve(near, goal, warm=field)
