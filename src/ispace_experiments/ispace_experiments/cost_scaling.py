"""Sec. V.D(2): the HPF planner's cost against fast marching's as the grid grows.

The paper: fast marching is O(N log N) in the N cells, the HPF a fixed number M of
averaging sweeps, "O(M)", so the HPF is "computationally more efficient than the fast
marching method as N increases". Measured on the same maps at 160 x 120 to 1280 x 960: the
``default`` world's configuration space (``sor.default_map``: its true obstacles on the
grid, grown by the UGV's size), each solver's CPU time for one solve from the goal, the
solvers taking turns (``cost.interleaved_cpu_times``): fast marching (scikit-fmm, the
baseline's planner), the paper's SOR (its fixed ``sor_iterations`` sweeps, numba) and this
project's exact solve (``method: mg``, multigrid-preconditioned CG). A sweep of SOR touches
every cell, so a fixed M is O(M N), not O(M): the claim is about how the ratio of the
times goes with N.
"""

from __future__ import annotations

import itertools
import math
from typing import Any

import numpy as np
from ispace_planner.fast_marching import travel_time
from ispace_planner.field import SolverConfig
from ispace_planner.harmonic import solve

from ispace_experiments.base import Claim, Context, Experiment, Result, Table, figure_axes
from ispace_experiments.cost import interleaved_cpu_times
from ispace_experiments.sor import default_map

SIZES = ((160, 120), (320, 240), (640, 480), (1280, 960))  # [cells] the grids
QUICK_SIZES = SIZES[:2]
REPS, QUICK_REPS = 5, 2  # timed solves per solver and size (the median is taken)
SOLVERS = ('fm', 'sor', 'mg')
LABELS = {'fm': 'fast marching (skfmm)', 'sor': "the paper's SOR (fixed sweeps)",
          'mg': 'exact HPF (mg CG)'}


def solve_times(occupied: np.ndarray, goal: tuple[int, int], reps: int) -> dict[str, float]:
    """Median CPU seconds of one solve from ``goal`` per solver (``SOLVERS``)."""
    sor = SolverConfig(method='sor')
    times = interleaved_cpu_times({
        'fm': lambda: travel_time(occupied, goal),
        'sor': lambda: solve(occupied, goal, config=sor),
        'mg': lambda: solve(occupied, goal),
    }, reps)
    return {name: float(np.median(t)) for name, t in times.items()}


def growth_exponent(cells: list[int], seconds: list[float]) -> float:
    """The exponent p of time ~ N^p, least squares in log-log (NaN below two sizes)."""
    if len(cells) < 2:
        return math.nan
    return float(np.polyfit(np.log(cells), np.log(seconds), 1)[0])


def _plot(ctx: Context, rows: list[dict[str, Any]]) -> str:
    fig, axes = figure_axes(1, 2, width=4.6, height=3.6)
    left, right = np.ravel(axes)
    n = [r['cells'] for r in rows]
    for i, name in enumerate(SOLVERS):
        left.plot(n, [r[f'{name}_ms'] for r in rows], marker='o', color=f'C{i}',
                  label=LABELS[name])
    for i, name in enumerate(SOLVERS[1:], start=1):
        right.plot(n, [r[f'{name}_over_fm'] for r in rows], marker='o', color=f'C{i}',
                   label=f'{LABELS[name]} / fast marching')
    right.axhline(1.0, color='k', lw=0.8, ls=':')
    for ax, label in ((left, 'CPU time of one solve [ms]'), (right, 'time ratio')):
        ax.set_xscale('log')
        ax.set_yscale('log')
        ax.set_xlabel('cells N')
        ax.set_ylabel(label)
        ax.legend(fontsize=6)
    fig.suptitle('Planner cost against the grid size (default world)')
    return ctx.save_figure(fig, 'cost_scaling.png')


def run(ctx: Context) -> Result:
    """Each solver's time per size; the claim: the HPF's cost grows slower than FM's."""
    sizes = QUICK_SIZES if ctx.quick else SIZES
    reps = QUICK_REPS if ctx.quick else REPS
    rows: list[dict[str, Any]] = []
    for w, h in sizes:
        occ, goal = default_map(w, h)
        t = solve_times(occ, goal, reps)
        ctx.log(f'cost-scaling: {w} x {h}: ' + ', '.join(f'{k} {1e3 * v:.1f} ms'
                                                         for k, v in t.items()))
        rows.append({'grid': f'{w} x {h}', 'cells': w * h,
                     **{f'{k}_ms': round(1e3 * v, 2) for k, v in t.items()},
                     'sor_over_fm': round(t['sor'] / t['fm'], 3),
                     'mg_over_fm': round(t['mg'] / t['fm'], 3)})
    data = ctx.write_csv('cost_scaling.csv', rows)
    cells = [r['cells'] for r in rows]
    p = {k: growth_exponent(cells, [r[f'{k}_ms'] for r in rows]) for k in SOLVERS}
    claims = []
    for name in ('sor', 'mg'):
        ratios = [r[f'{name}_over_fm'] for r in rows]
        falling = all(b < a for a, b in itertools.pairwise(ratios))
        claims.append(Claim(
            quantity=f'{LABELS[name]} against fast marching as N grows',
            ours=(f'time ~ N^{p[name]:.2f} against fast marching N^{p["fm"]:.2f}; ratio '
                  f'{ratios[0]:.2f} at {rows[0]["grid"]} to {ratios[-1]:.2f} at '
                  f'{rows[-1]["grid"]}'),
            paper='HPF O(M) against fast marching O(N log N): HPF more efficient as N '
                  'increases',
            figure='Sec. V.D(2)', agrees=falling and ratios[-1] < 1.0))
    summary = ('one solve on the default world from '
               f'{rows[0]["grid"]} to {rows[-1]["grid"]}: fast marching grows as '
               f'N^{p["fm"]:.2f}, the paper\'s SOR as N^{p["sor"]:.2f} (its fixed sweeps each '
               f'touch every cell), the exact HPF as N^{p["mg"]:.2f}; at {rows[-1]["grid"]} '
               f'SOR takes {rows[-1]["sor_over_fm"]:.2f} and the exact HPF '
               f'{rows[-1]["mg_over_fm"]:.2f} times fast marching\'s time')
    notes = (f'CPU time, the median of {reps} solves per solver and size, the solvers taking '
             "turns, OpenCV on one thread. The same map at every size: the default world's "
             'obstacles drawn on the grid and grown by 0.13 m (body radius and clearance '
             f'margin). SOR: {SolverConfig().sor_iterations} sweeps, omega '
             f"{SolverConfig().sor_omega} (the planner's defaults; the `sor` experiment "
             "shows where they leave stalled cells). Agrees when the HPF's time over fast "
             "marching's falls at every step of N and is below 1 at the largest grid.")
    return Result(claims=claims, summary=summary,
                  tables=[Table('one solve per size [ms]', rows)],
                  figures=[_plot(ctx, rows)], data=[data], notes=notes)


EXPERIMENT = Experiment('cost-scaling', 'Sec. V.D(2)',
                        'HPF against fast marching solve time as the grid grows', run)
