"""Sec. III.B: the paper's fixed-count SOR against the exact harmonic solve, by grid size.

The paper solves eq. (7) by successive over-relaxation on phi with a fixed number of
sweeps for a given workspace size and resolution ("O(k)"). Measured here on the
``default`` world's configuration space (its true obstacles on the camera grid, grown by
the UGV's size as the planner grows edges) at 80 x 60 to 640 x 480, and on a maze of
``ispace_planner.gridmaps`` at growing resolution: the share of the free cells reachable
from the goal where the SOR field stalls (no strictly higher neighbour of log(1 - phi):
flat or a false local extremum, the robot stops) after the planner's default
``sor_iterations``, and the sweeps a relaxation needs before no cell stalls
(``ispace_planner.sor.stall_history``). The exact solve (``harmonic.solve``) gives the
cells where 1 - phi is below half a float's epsilon: there phi rounds to 1 however long
SOR runs.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
from ispace_camera.render import RenderConfig, obstacle_mask
from ispace_common.geometry import image_to_grid, nearest_cell
from ispace_planner.configuration_space import grow
from ispace_planner.field import SolverConfig
from ispace_planner.gridmaps import maze
from ispace_planner.harmonic import solve
from ispace_planner.sor import checkpoints, stall_history
from ispace_sim.world import load_world
from numpy.typing import NDArray

from ispace_experiments.base import Claim, Context, Experiment, Result, Table, figure_axes

SIZES = ((80, 60), (160, 120), (320, 240), (640, 480))  # [px] of the default world's grid
QUICK_SIZES = SIZES[:2]
MAZE_ROOMS = 6  # the maze's rooms a side; its corridors grow with the resolution
MAZE_CORRIDORS = (5, 11, 23, 47)  # [cells] a corridor's width at each resolution
QUICK_MAZE = MAZE_CORRIDORS[:2]
GROWTH = 0.13  # [m] the planner's: body radius 0.12 + clearance margin 0.01
PAPER_SIZE = (320, 240)  # the paper's camera grid
CAP_PER_CELL = 6  # at most this many sweeps per cell of the grid's longer side + shorter side
RATIO = 1.1  # checkpoints ~10 % apart: the sweeps needed are known to that
EPS_HALF = np.finfo(float).eps / 2  # below it 1 - phi is lost in phi


def default_map(width: int, height: int) -> tuple[NDArray[np.bool_], tuple[int, int]]:
    """The default world's configuration space on a ``width`` x ``height`` grid, its goal."""
    world = load_world('default')
    res = world.width / width
    occ = image_to_grid(obstacle_mask(world, RenderConfig(width_px=width, height_px=height)))
    goal = world.robots[0].goal
    assert goal is not None  # the default world has one
    return grow(occ, GROWTH / res), nearest_cell(goal[0], goal[1], res)


def maze_map(corridor: int) -> tuple[NDArray[np.bool_], tuple[int, int]]:
    """The maze with corridors ``corridor`` cells wide, the goal in its first room."""
    occ = maze(MAZE_ROOMS, corridor, seed=3)
    return occ, (1 + corridor // 2, 1 + corridor // 2)


def measure(name: str, occ: NDArray[np.bool_], goal: tuple[int, int]) -> dict[str, Any]:
    """Stalls after the default sweeps, the sweeps to none, and the exact solve's depth."""
    cfg = SolverConfig()
    h, w = occ.shape
    t0 = time.perf_counter()
    exact = solve(occ, goal)
    exact_s = time.perf_counter() - t0
    fixed = stall_history(occ, goal, omega=cfg.sor_omega, sweeps=[cfg.sor_iterations])
    cap = CAP_PER_CELL * (h + w)
    t0 = time.perf_counter()
    hist = stall_history(occ, goal, omega=cfg.sor_omega,
                         sweeps=checkpoints(10, cap, ratio=RATIO))
    sor_s = time.perf_counter() - t0
    reach = exact.reachable
    deep = int((reach & (exact.log_u < math.log(EPS_HALF))).sum())
    return {'map': name, 'height': h, 'width': w, 'reachable_cells': fixed.cells,
            'fixed_sweeps': cfg.sor_iterations, 'stall_share_fixed': round(fixed.share(), 5),
            'sweeps_to_no_stall': hist.first_clear, 'sweeps_cap': cap,
            'stall_share_at_cap': round(hist.share(), 5) if hist.first_clear is None else 0.0,
            'below_eps_cells': deep, 'min_log10_u': round(float(exact.log_u[reach].min())
                                                         / math.log(10), 1),
            'exact_stalls': exact.stalls, 'exact_s': round(exact_s, 4), 'sor_s': round(sor_s, 3),
            '_history': hist}


def _fit(rows: list[dict[str, Any]]) -> float:
    """The exponent p of sweeps ~ side^p over the rows that reached no stall (NaN: < 2)."""
    pts = [(math.log(max(r['height'], r['width'])), math.log(r['sweeps_to_no_stall']))
           for r in rows if r['sweeps_to_no_stall']]
    if len(pts) < 2:
        return math.nan
    x, y = np.array(pts).T
    return float(np.polyfit(x, y, 1)[0])


def _plot(ctx: Context, rows: list[dict[str, Any]]) -> str:
    """Stall share against sweeps per map, and the sweeps needed against the grid size."""
    fig, axes = figure_axes(1, 2, width=4.8, height=3.6)
    left, right = np.ravel(axes)
    for i, r in enumerate(rows):
        hist = r['_history']
        share = np.array(hist.stalls, float) / max(1, hist.cells)
        left.plot(hist.sweeps, np.maximum(share, 1e-6), color=f'C{i}',
                  ls='-' if r['map'] == 'default' else '--',
                  label=f'{r["map"]} {r["width"]}x{r["height"]}')
    left.axvline(SolverConfig().sor_iterations, color='k', lw=0.8, ls=':',
                 label='planner default')
    left.set_xscale('log')
    left.set_yscale('log')
    left.set_xlabel('SOR sweeps')
    left.set_ylabel('stalled share of reachable cells (1e-6: none)')
    left.legend(fontsize=6)
    sides = set()
    for name, marker, colour in (('default', 'o', 'C0'), ('maze', 's', 'C3')):
        mine = [r for r in rows if r['map'] == name]
        side = [max(r['height'], r['width']) for r in mine]
        if name == 'default':
            sides.update(side)
        need = [r['sweeps_to_no_stall'] or np.nan for r in mine]
        if any(np.isfinite(need)):
            right.plot(side, need, marker=marker, color=colour,
                       label=f'{name}: sweeps to no stall')
        never = [s for s, n in zip(side, need, strict=True) if not np.isfinite(n)]
        if never:
            caps = [r['sweeps_cap'] for r in mine if not r['sweeps_to_no_stall']]
            right.plot(never, caps, marker=marker, color=colour, ls='none', mfc='none',
                       label=f'{name}: still stalls at the cap')
    right.axhline(SolverConfig().sor_iterations, color='k', lw=0.8, ls=':')
    right.set_xscale('log')
    right.set_yscale('log')
    right.minorticks_off()
    right.set_xticks(sorted(sides), [str(v) for v in sorted(sides)], fontsize=7)
    right.set_xlabel('grid side [cells]')
    right.set_ylabel('sweeps')
    right.legend(fontsize=6)
    fig.suptitle("The paper's SOR (omega 1.9) against the exact solve")
    return ctx.save_figure(fig, 'sor_stalls.png')


def run(ctx: Context) -> Result:
    """Stall statistics of the paper's SOR on the default world and a maze, by size."""
    rows = [measure('default', *default_map(w, h))
            for w, h in (QUICK_SIZES if ctx.quick else SIZES)]
    rows += [measure('maze', *maze_map(c)) for c in (QUICK_MAZE if ctx.quick else MAZE_CORRIDORS)]
    public = [{k: v for k, v in r.items() if not k.startswith('_')} for r in rows]
    data = ctx.write_csv('sor.csv', public)
    fixed = SolverConfig().sor_iterations
    paper = [r for r in rows if r['map'] == 'default' and (r['width'], r['height']) == PAPER_SIZE]
    defaults = [r for r in rows if r['map'] == 'default']
    mazes = [r for r in rows if r['map'] == 'maze']
    p = _fit(defaults)
    claims = []
    if paper:
        r = paper[0]
        claims.append(Claim(
            quantity=f"{fixed} fixed sweeps at the paper's 320 x 240 (default world)",
            ours=(f'{100 * r["stall_share_fixed"]:.2f} % of {r["reachable_cells"]} cells stall; '
                  f'no stall from {r["sweeps_to_no_stall"]} sweeps'),
            paper='a fixed number of iterations for a given size and resolution',
            figure='Sec. III.B', agrees=r['stall_share_fixed'] == 0))
    worst = max(defaults, key=lambda r: r['stall_share_fixed'])
    claims.append(Claim(
        quantity=f'{fixed} fixed sweeps at every size of the default world',
        ours=(', '.join(f'{r["width"]}x{r["height"]}: {100 * r["stall_share_fixed"]:.2f} %'
                        for r in defaults) + f' stall (worst {worst["width"]}x'
              f'{worst["height"]})'),
        paper='O(k): a fixed count suffices', figure='Sec. III.B',
        agrees=all(r['stall_share_fixed'] == 0 for r in defaults)))
    claims.append(Claim(
        quantity='sweeps needed to leave no stall, against the grid side',
        ours=(', '.join(f'{max(r["height"], r["width"])}: {r["sweeps_to_no_stall"] or "none"}'
                        for r in defaults) + f' (~ side^{p:.2f})'),
        paper='a fixed count per size (grows with the size)', figure='Sec. III.B',
        agrees=all(r['sweeps_to_no_stall'] for r in defaults)))
    claims.append(Claim(
        quantity='a maze (corridors): sweeps needed to leave no stall',
        ours=(', '.join(f'{r["width"]}: ' + (str(r['sweeps_to_no_stall'])
                                             if r['sweeps_to_no_stall'] else
                                             f'none in {r["sweeps_cap"]} '
                                             f'({100 * r["stall_share_at_cap"]:.0f} % stall)')
                        for r in mazes)
              + '; 1 - phi below eps/2 in '
              + ', '.join(f'{100 * r["below_eps_cells"] / max(1, r["reachable_cells"]):.0f} %'
                          for r in mazes) + ' of the cells'),
        paper='a fixed count per size suffices', figure='Sec. III.B',
        agrees=all(r['sweeps_to_no_stall'] for r in mazes)))
    summary = ('the fixed count ' + ("leaves no stall at the paper's 320 x 240"
                                     if claims[0].agrees else 'leaves stalls at 320 x 240')
               if paper else 'the quick sizes only') + (
        f'; the sweeps needed grow as side^{p:.1f} on the default world' if math.isfinite(p)
        else '') + ('; in a maze phi rounds to 1 down the corridors and the stalls never go'
                    if not claims[-1].agrees else '')
    notes = (f"SOR: red-black, omega {SolverConfig().sor_omega}, from phi = 1 (the paper's "
             'start), checked at sweep counts ~10 % apart up to '
             f'{CAP_PER_CELL} x (height + width); stall: a reachable cell without a strictly '
             'higher 4-neighbour of log(1 - phi). Default world: true obstacles on the grid '
             f'grown by {100 * GROWTH:.0f} cm. Maze: `gridmaps.maze({MAZE_ROOMS}, corridor, '
             'seed=3)`, the same maze at finer cells. Exact solve: `harmonic.solve` (stalls '
             'in the exact field: the `exact_stalls` column).')
    return Result(claims=claims, summary=summary,
                  tables=[Table('per map and size', [
                      {k: r[k] for k in ('map', 'width', 'height', 'reachable_cells',
                                         'stall_share_fixed', 'sweeps_to_no_stall',
                                         'stall_share_at_cap', 'below_eps_cells',
                                         'min_log10_u', 'exact_stalls')} for r in public])],
                  figures=[_plot(ctx, rows)], data=[data], notes=notes)


EXPERIMENT = Experiment('sor', 'Sec. III.B',
                        "the paper's fixed-count SOR against the exact solve, by grid size", run)
