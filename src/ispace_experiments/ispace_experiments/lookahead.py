"""Figs. 11-14: a fixed look-ahead delta_L of 1 to 6 cells against the dynamic look-ahead.

The paper's NC (``--nc paper``) on the ``default`` world, from the start's S-bend up to
:data:`GOAL` (the whole route costs three times the runs' time), with the tracker's
delta_L held at 1 to 6 cells (control's ``fixed_lookahead_steps``, by a parameter file) or
chosen by eq. (11a) (the dynamic look-ahead, the paper's NC as it is), at no delay and at
:data:`HIGH_DELAY` (Fig. 12). The dynamic runs' delta_L is replayed offline
(:func:`~ispace_experiments.common.replayed_lookahead`), as the runs do not record
it. Claims: the error grows and the time falls with delta_L (Fig. 13), and the dynamic
look-ahead improves both over the fixed ones (Fig. 14).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ispace_experiments.base import Claim, Context, Experiment, Result, Table, figure_axes
from ispace_experiments.common import (
    Run,
    condition_table,
    draw_world,
    fmt,
    mean_of,
    replayed_lookahead,
    run_rows,
    select,
    trajectory,
)

WORLD = 'default'
GOAL = (1.1, 2.0)  # [m]: the default start's S-bend, between the red box and the purple disc
QUICK_GOAL = (0.6, 1.4)  # [m]: the first bend only
FIXED = (1, 2, 3, 4, 5, 6)  # the paper's fixed delta_L [cells]
QUICK_FIXED = (2, 6)
DYNAMIC = 0  # fixed_lookahead_steps 0: eq. (11a)'s delta_L
HIGH_DELAY = 0.6  # [s] of loop delay (Fig. 12's 'high network delay')
TIME_LIMIT = 150.0  # [s] of sim time: delta_L = 1 at the high delay needs ~75 s
# The least rank correlation of a figure with delta_L that counts as 'grows' (or, negated,
# 'falls'): six delta_L values, so one swapped neighbour pair still passes.
TREND = 0.6


def _runs(ctx: Context, delays: tuple[float, ...], steps: tuple[int, ...],
          goal: tuple[float, float]) -> list[Run]:
    """Every (delay, delta_L) once per seed, in one batch."""
    keys: list[tuple[dict[str, Any], int]] = [({'delay_s': d, 'delta_l': k}, seed)
                                              for d in delays for k in steps
                                              for seed in ctx.seeds]
    configs = [ctx.config(f'd{c["delay_s"]:g}_L{c["delta_l"]}_s{seed}', seed=seed,
                          world=WORLD, goal=goal, nc='paper', time_limit=TIME_LIMIT,
                          uplink_delay=c['delay_s'] / 2, downlink_delay=c['delay_s'] / 2,
                          params_file=ctx.params_file(
                              f'lookahead_{int(c["delta_l"])}',
                              {'/**/control': {'fixed_lookahead_steps': int(c['delta_l'])}}))
               for c, seed in keys]
    summaries = ctx.runs(configs)
    return [Run(c, seed, config, s)
            for (c, seed), config, s in zip(keys, configs, summaries, strict=True)]


def _time(run: Run) -> float:
    """Total time [s]; a run that did not arrive counts as the time limit (a lower bound)."""
    t = run.value('total_time_s')
    return t if math.isfinite(t) else TIME_LIMIT


def _ranks(v: np.ndarray) -> np.ndarray:
    """Ranks 0..n-1 of ``v`` (ties share their mean rank)."""
    order = np.argsort(v, kind='stable')
    ranks = np.empty(len(v))
    ranks[order] = np.arange(len(v), dtype=float)
    for value in np.unique(v):
        tied = v == value
        ranks[tied] = ranks[tied].mean()
    return ranks


def rank_correlation(x: list[float], y: list[float]) -> float:
    """Spearman's rank correlation of ``x`` and ``y`` (NaN for fewer than 2 or no spread)."""
    a, b = np.asarray(x, float), np.asarray(y, float)
    if len(a) < 2:
        return math.nan
    ra, rb = _ranks(a), _ranks(b)
    if ra.std() == 0 or rb.std() == 0:
        return math.nan
    return float(np.corrcoef(ra, rb)[0, 1])


def _means(runs: list[Run], delay: float, steps: tuple[int, ...],
           metric: str) -> list[float]:
    """The mean over seeds of ``metric`` ('time': total time, censored) for each delta_L."""
    out = []
    for k in steps:
        group = select(runs, delay_s=delay, delta_l=k)
        out.append(float(np.mean([_time(r) for r in group])) if metric == 'time'
                   else mean_of(group, metric))
    return out


def _trend_claim(runs: list[Run], delay: float, steps: tuple[int, ...], metric: str, *,
                 grows: bool, figure: str) -> Claim:
    """Whether ``metric`` grows (or falls) with the fixed delta_L at ``delay``."""
    values = _means(runs, delay, steps, metric)
    rho = rank_correlation([float(k) for k in steps], values)
    name = 'total time [s]' if metric == 'time' else metric.replace('_cm', ' [cm]')
    text = ', '.join(f'{k}: {fmt(v, 1 if metric == "time" else 2)}'
                     for k, v in zip(steps, values, strict=True))
    agrees = (rho >= TREND if grows else rho <= -TREND) if math.isfinite(rho) else None
    return Claim(quantity=f'{name.replace("_", " ")} against fixed delta_L at {delay:g} s delay',
                 ours=f'rank correlation {fmt(rho)} (delta_L: {text})',
                 paper=('error grows with delta_L' if grows
                        else 'total time falls with delta_L'), figure=figure, agrees=agrees)


def _dynamic_claim(runs: list[Run], delay: float, steps: tuple[int, ...]) -> Claim:
    """Fig. 14: whether the dynamic look-ahead beats every fixed one on both time and error."""
    dyn = select(runs, delay_s=delay, delta_l=DYNAMIC)
    t_dyn, e_dyn = float(np.mean([_time(r) for r in dyn])), mean_of(dyn, 'mean_error_cm')
    beaten, beating = [], []
    for k, t, e in zip(steps, _means(runs, delay, steps, 'time'),
                       _means(runs, delay, steps, 'mean_error_cm'), strict=True):
        if t_dyn < t and e_dyn < e:
            beaten.append(k)
        if t < t_dyn and e < e_dyn:
            beating.append(k)
    ours = (f'dynamic {fmt(t_dyn, 1)} s, mean error {fmt(e_dyn)} cm; better on both than '
            f'delta_L {beaten or "none"}, worse on both than {beating or "none"}')
    return Claim(quantity=f'dynamic against fixed look-ahead at {delay:g} s delay',
                 ours=ours, paper='dynamic improves both the time and the error',
                 figure='Fig. 14', agrees=len(beaten) == len(steps))


def _plot_paths(ctx: Context, runs: list[Run], delays: tuple[float, ...],
                steps: tuple[int, ...]) -> str:
    """Figs. 11, 12, 14: the first seed's trajectories, one panel per delay."""
    fig, axes = figure_axes(1, len(delays), width=4.6, height=4.2)
    for ax, delay in zip(np.ravel(np.asarray(axes, dtype=object)), delays, strict=True):
        draw_world(ax, WORLD)
        for i, k in enumerate((*steps, DYNAMIC)):
            shown = select(runs, delay_s=delay, delta_l=k)
            tr = trajectory(shown[0]) if shown else {}
            if not tr:
                continue
            t = shown[0].value('total_time_s')
            label = ('dynamic' if k == DYNAMIC else f'delta_L = {k}') + f', T = {fmt(t, 1)} s'
            ax.plot(tr['x'], tr['y'], lw=2.0 if k == DYNAMIC else 1.0,
                    color='k' if k == DYNAMIC else f'C{i}', label=label)
        goal = runs[0].summary['goal']
        ax.plot(*goal, 'k*', ms=9)
        xs = [float(v) for r in runs for v in trajectory(r).get('x', [])]
        ys = [float(v) for r in runs for v in trajectory(r).get('y', [])]
        if xs:
            ax.set_xlim(min(xs) - 0.3, max(xs) + 0.3)
            ax.set_ylim(min(ys) - 0.3, max(ys) + 0.3)
        ax.set_title(f'{delay:g} s network delay')
        ax.legend(fontsize=6, loc='lower right')
    fig.suptitle('Fixed look-ahead delta_L against the dynamic one (--nc paper, seed '
                 f'{runs[0].seed})')
    return ctx.save_figure(fig, 'fig11_12_14_paths.png')


def _plot_trends(ctx: Context, runs: list[Run], delays: tuple[float, ...],
                 steps: tuple[int, ...]) -> str:
    """Fig. 13: error and total time against delta_L; the dynamic look-ahead as a line."""
    fig, grid = figure_axes(1, 3, width=3.8, height=3.2)
    axes = np.ravel(grid)
    metrics = (('mean_error_cm', 'mean error [cm]'), ('max_error_cm', 'max error [cm]'),
               ('time', 'total time [s]'))
    for ax, (metric, label) in zip(axes, metrics, strict=True):
        for i, delay in enumerate(delays):
            ax.plot(steps, _means(runs, delay, steps, metric), 'o-', color=f'C{i}',
                    label=f'fixed, {delay:g} s')
            dyn = select(runs, delay_s=delay, delta_l=DYNAMIC)
            value = (float(np.mean([_time(r) for r in dyn])) if metric == 'time'
                     else mean_of(dyn, metric))
            ax.axhline(value, color=f'C{i}', ls='--', lw=1, label=f'dynamic, {delay:g} s')
        ax.set_xlabel('delta_L [cells]')
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.suptitle('Error and total time against the look-ahead (mean over seeds; time of a '
                 'run that did not arrive: the limit)')
    return ctx.save_figure(fig, 'fig13_error_time.png')


def _lookahead_row(run: Run) -> dict[str, Any]:
    """The dynamic runs' replayed delta_L (mean, range); the fixed runs' own."""
    if run.condition['delta_l'] != DYNAMIC:
        k = run.condition['delta_l']
        return {'delta_l_mean': k, 'delta_l_min': k, 'delta_l_max': k}
    steps = replayed_lookahead(run)
    if not len(steps):
        return {'delta_l_mean': None, 'delta_l_min': None, 'delta_l_max': None}
    return {'delta_l_mean': round(float(steps.mean()), 2), 'delta_l_min': int(steps.min()),
            'delta_l_max': int(steps.max())}


def run(ctx: Context) -> Result:
    """The fixed and dynamic look-ahead runs; Fig. 13's trends and Fig. 14's comparison."""
    delays = (0.0,) if ctx.quick else (0.0, HIGH_DELAY)
    steps = QUICK_FIXED if ctx.quick else FIXED
    runs = _runs(ctx, delays, (*steps, DYNAMIC), QUICK_GOAL if ctx.quick else GOAL)
    rows = run_rows(runs)
    for row, r in zip(rows, runs, strict=True):
        row.update(_lookahead_row(r))
    data = ctx.write_csv('lookahead.csv', rows)
    claims = []
    for delay in delays:
        claims.append(_trend_claim(runs, delay, steps, 'mean_error_cm', grows=True,
                                   figure='Fig. 13' if delay == 0 else 'Fig. 12'))
        claims.append(_trend_claim(runs, delay, steps, 'time', grows=False, figure='Fig. 13'))
        claims.append(_dynamic_claim(runs, delay, steps))
    table = condition_table(runs, ['delay_s', 'delta_l'])
    for t in table:
        t['delta_l'] = 'dynamic' if t['delta_l'] == DYNAMIC else t['delta_l']
        mine = [row for row in rows if row['delay_s'] == t['delay_s']
                and row['delta_l'] == (DYNAMIC if t['delta_l'] == 'dynamic' else t['delta_l'])]
        means = [row['delta_l_mean'] for row in mine if row['delta_l_mean'] is not None]
        t['delta_L used (mean)'] = fmt(float(np.mean(means)), 1) if means else '-'
    figures = [_plot_paths(ctx, runs, delays, steps), _plot_trends(ctx, runs, delays, steps)]
    parts = []
    for n, delay in enumerate(delays):
        grows, falls, dyn = claims[3 * n:3 * n + 3]
        parts.append(f'at {delay:g} s the error ' + ('grows' if grows.agrees else
                                                    'does not grow clearly')
                     + ' and the time ' + ('falls' if falls.agrees else 'does not fall')
                     + ' with delta_L, and the dynamic look-ahead '
                     + ('beats every fixed one on both' if dyn.agrees else
                        'is not better on both than every fixed one'))
    summary = '; '.join(parts)
    notes = (f'Route: `{WORLD}` from its start to {QUICK_GOAL if ctx.quick else GOAL} m, '
             '`--nc paper`, Case 5 camera noise and start jitter per seed. delta_L fixed by '
             '`fixed_lookahead_steps` (parameter files in `params/`); dynamic: eq. (11a) '
             "with the paper's one-cell probe and the floor of |A|. The dynamic runs' delta_L "
             "is replayed offline on the start frame's field (the runs do not record it). "
             f'A run that did not arrive within {TIME_LIMIT:.0f} s counts as that time in the '
             'trends. Rank correlation: Spearman over the delta_L values of the means over '
             f'seeds; a trend holds at |rho| >= {TREND}.')
    return Result(claims=claims, summary=summary, tables=[Table('per delay and delta_L', table)],
                  figures=figures, data=[data], notes=notes)


EXPERIMENT = Experiment('lookahead', 'Figs. 11-14',
                        'fixed look-ahead delta_L 1 to 6 against the dynamic look-ahead', run)
