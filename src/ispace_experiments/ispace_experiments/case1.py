"""Fig. 18 (Case 1): each world's distance error against time, the three NCs.

Every packaged world but the unreachable one (its own experiment, Fig. 25) is run by each
NC from each seed's jittered start, without network delay (Case 2 is the delay study). The
claim: the error to the ideal path stays within the paper's 2 cm mean and 5 cm max.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from ispace_bringup.nc import NC_NAMES

from ispace_experiments.base import (
    Claim,
    Context,
    Experiment,
    Result,
    Table,
    figure_axes,
)
from ispace_experiments.common import (
    NC_LABELS,
    Run,
    arrivals,
    condition_table,
    fmt,
    mean_of,
    reachable_worlds,
    run_rows,
    select,
    sweep,
    trajectory,
)

PAPER_MEAN_CM = 2.0  # Sec. VI.A: 'average and maximum distance error of 2 to 5 cm'
PAPER_MAX_CM = 5.0
SERIES_STEP = 10  # every 10th trajectory sample (50 Hz) in the error-vs-time CSV: 5 Hz


def _span(v: list[float]) -> str:
    """'lo-hi' of the worlds' figures ('x' when there is one)."""
    lo, hi = fmt(min(v)), fmt(max(v))
    return lo if lo == hi else f'{lo}-{hi}'


def _claim(nc: str, runs: list[Run], worlds: list[str]) -> Claim:
    """The Case 1 claim for one NC over every world (mean over seeds of each figure)."""
    means = {w: mean_of(select(runs, world=w), 'mean_error_cm') for w in worlds}
    maxes = {w: mean_of(select(runs, world=w), 'max_error_cm') for w in worlds}
    arrived = arrivals(runs)
    collisions = sum(int(r.summary.get('collisions') or 0) for r in runs)
    worst = max(worlds, key=lambda w: maxes[w] if np.isfinite(maxes[w]) else np.inf)
    agrees = (arrived == len(runs) and collisions == 0
              and all(means[w] <= PAPER_MEAN_CM and maxes[w] <= PAPER_MAX_CM for w in worlds))
    ours = (f'mean {_span(list(means.values()))} cm, max {_span(list(maxes.values()))} cm '
            f'(worst: {worst}); {arrived}/{len(runs)} arrived, {collisions} collisions')
    return Claim(quantity=f'`{nc}`: every world, error to the ideal path (mean over seeds), '
                          'arrived, no collision',
                 ours=ours, paper=f'mean {PAPER_MEAN_CM:g} cm, max {PAPER_MAX_CM:g} cm '
                 '("2 to 5 cm", 1 % of the workspace)', figure='Fig. 18', agrees=agrees)


def _plot(ctx: Context, runs: list[Run], worlds: list[str], ncs: tuple[str, ...]) -> str:
    """The paper's layout: each world's picture beside its error-against-time graph."""
    import matplotlib.image as mpimg

    fig, axes = figure_axes(len(worlds), 2, width=5.0, height=3.0)
    axes = np.asarray(axes).reshape(len(worlds), 2)
    for i, world in enumerate(worlds):
        picture, graph = axes[i]
        pictured = 'paper' if 'paper' in ncs else ncs[0]  # the paper's own method
        shown = select(runs, world=world, nc=pictured)[0]
        overlay = shown.out / 'overlay.png'
        if overlay.exists():
            picture.imshow(mpimg.imread(str(overlay)))
        picture.set_title(f'{world}: --nc {pictured}, seed {shown.seed}', fontsize=9)
        picture.axis('off')
        for k, nc in enumerate(ncs):
            for j, run in enumerate(select(runs, world=world, nc=nc)):
                tr = trajectory(run)
                if not tr:
                    continue
                graph.plot(tr['t'], 100 * tr['error_m'], color=f'C{k}', lw=1.0,
                           alpha=1.0 if j == 0 else 0.35,
                           label=NC_LABELS.get(nc, nc) if j == 0 else None)
        graph.set_ylabel('distance error [cm]')
        graph.set_xlabel('time [s]')
        graph.grid(alpha=0.3)
        graph.legend(fontsize=7)
    fig.suptitle('Case 1: distance error against time (each seed; first seed bold)', y=1.01)
    fig.tight_layout()
    return ctx.save_figure(fig, 'fig18_error_vs_time.png')


def _series(runs: list[Run]) -> list[dict[str, Any]]:
    """The error-against-time samples of every run (5 Hz), for the CSV."""
    rows = []
    for run in runs:
        tr = trajectory(run)
        for t, e in zip(tr.get('t', [])[::SERIES_STEP], tr.get('error_m', [])[::SERIES_STEP],
                        strict=True):
            rows.append({'world': run.condition['world'], 'nc': run.condition['nc'],
                         'seed': run.seed, 't_s': round(float(t), 3),
                         'error_cm': round(100 * float(e), 3)})
    return rows


def run(ctx: Context) -> Result:
    """Each world (but the unreachable one) by each NC and seed, without delay."""
    worlds = ['empty'] if ctx.quick else list(reachable_worlds())
    ncs = NC_NAMES
    runs = sweep(ctx, [{'world': w, 'nc': nc} for w in worlds for nc in ncs])
    data = [ctx.write_csv('case1_runs.csv', run_rows(runs)),
            ctx.write_csv('case1_error_vs_time.csv', _series(runs))]
    claims = [_claim(nc, select(runs, nc=nc), worlds) for nc in ncs]
    agree = [nc for nc, c in zip(ncs, claims, strict=True) if c.agrees]
    summary = (f'{len(agree)} of {len(ncs)} NCs ({", ".join(agree) or "none"}) keep the '
               f"error within the paper's {PAPER_MEAN_CM:g} cm mean and {PAPER_MAX_CM:g} cm "
               f'max on every world ({", ".join(worlds)}), arriving without collision')
    return Result(claims=claims, summary=summary,
                  tables=[Table('per world and NC (mean ± std over seeds)',
                                condition_table(runs, ['world', 'nc']))],
                  figures=[_plot(ctx, runs, worlds, ncs)], data=data,
                  notes='No network delay (Case 2 is the delay study); the camera noise and '
                        'start jitter of every experiment. Error: distance from the true '
                        'position to the ideal path (HPF NCs: the path down the first '
                        "frame's field; the baseline: its first fast marching plan).")


EXPERIMENT = Experiment('case1', 'Fig. 18', 'each world: distance error against time, the '
                        'three NCs', run)
