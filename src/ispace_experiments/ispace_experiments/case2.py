"""Fig. 19 (Case 2): mean and max error and total time against the network delay.

The three NCs at every delay of 0, 0.1, ... 1.2 s on the ``default`` world, and the
``ispace`` NC with each delay compensation mode of the controller at fewer delays (its
default mode's runs are the NC's own). The claims, per NC: at 0.3 s a mean error of about
1 cm and a max under 5 cm, at 1.2 s a max of at most 20 cm, and an error that grows with
the delay.
"""

from __future__ import annotations

import math

import numpy as np
from ispace_bringup.nc import NC_NAMES
from ispace_control.controller import COMPENSATIONS, ControllerConfig
from scipy import stats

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
    TIME_LIMIT,
    TIME_PER_DELAY,
    Run,
    arrivals,
    condition_table,
    fmt,
    groups,
    mean_of,
    plot_against_delay,
    run_rows,
    select,
    sweep,
)

WORLD = 'default'
DELAYS = tuple(round(0.1 * i, 1) for i in range(13))  # [s] Fig. 19's 0 to 1.2 s
MODE_DELAYS = (0.3, 0.6, 1.2)  # [s] the compensation modes (without delay all agree)
QUICK_DELAYS = (0.3, 1.2)
# Sec. VI.B: 'at 0.3 s ... a mean distance error of 1 cm and a maximum error less than
# 5 cm. Even with delays as large as 1.2 s, the maximum error is 20 cm'
PAPER_MEAN_03_CM = 1.0
PAPER_MAX_03_CM = 5.0
PAPER_MAX_12_CM = 20.0
# 'the distance error increases exponentially with increase in network delay': we check
# the trend (Spearman's rank correlation of the max error with the delay), not the shape
GROWS_RHO = 0.5


def _at(runs: list[Run], delay: float, metric: str) -> float:
    return mean_of(select(runs, delay_s=delay), metric)


def _arrived(runs: list[Run], delay: float) -> tuple[int, int]:
    """(runs that arrived, runs) at a delay."""
    mine = select(runs, delay_s=delay)
    return arrivals(mine), len(mine)


def _claims(nc: str, runs: list[Run], delays: tuple[float, ...]) -> list[Claim]:
    """The Case 2 claims of one NC (figures: means over seeds)."""
    mean03, max03 = _at(runs, 0.3, 'mean_error_cm'), _at(runs, 0.3, 'max_error_cm')
    max12 = _at(runs, 1.2, 'max_error_cm')
    curve = [(d, _at(runs, d, 'max_error_cm')) for d in delays]
    curve = [(d, m) for d, m in curve if math.isfinite(m)]
    if len(curve) > 2:
        rho = float(stats.spearmanr([d for d, _ in curve], [m for _, m in curve])[0])
    else:  # two delays: the sign of the change
        rho = float(np.sign(curve[1][1] - curve[0][1])) if len(curve) == 2 else math.nan
    growth = f'{fmt(curve[0][1])} cm at {curve[0][0]:g} s to {fmt(curve[-1][1])} cm at ' \
             f'{curve[-1][0]:g} s' if curve else '-'
    # the error of a run that stopped short covers only part of the way: arrival counts
    all03, all12 = _arrived(runs, 0.3), _arrived(runs, 1.2)
    return [
        Claim(f'`{nc}`: at 0.3 s, mean / max error [cm], every run arrived',
              f'{fmt(mean03)} / {fmt(max03)}, arrived {all03[0]}/{all03[1]}',
              f'{PAPER_MEAN_03_CM:g} / < {PAPER_MAX_03_CM:g}', 'Fig. 19',
              None if not math.isfinite(max03) else
              bool(mean03 <= PAPER_MEAN_03_CM and max03 < PAPER_MAX_03_CM
                   and all03[0] == all03[1])),
        Claim(f'`{nc}`: at 1.2 s, max error [cm], every run arrived',
              f'{fmt(max12)}, arrived {all12[0]}/{all12[1]}', f'{PAPER_MAX_12_CM:g}',
              'Fig. 19', None if not math.isfinite(max12) else
              bool(max12 <= PAPER_MAX_12_CM and all12[0] == all12[1])),
        Claim(f'`{nc}`: the max error grows with the delay (Spearman rho)',
              f'rho {fmt(rho)}: {growth}', 'grows (exponentially)', 'Fig. 19',
              None if not math.isfinite(rho) else bool(rho >= GROWS_RHO)),
    ]


def _plot(ctx: Context, runs: list[Run], line: str, labels: dict[str, str],
          filename: str, title: str) -> str:
    """Fig. 19's layout: mean error, max error and total time against the delay."""
    fig, axes = figure_axes(1, 3, width=4.2, height=3.4)
    panels = (('mean_error_cm', 'mean distance error [cm]'),
              ('max_error_cm', 'max distance error [cm]'),
              ('total_time_s', 'total time [s] (arrived runs)'))
    for ax, (metric, ylabel) in zip(np.ravel(axes), panels, strict=True):
        plot_against_delay(ax, runs, metric, line=line, labels=labels)
        ax.set_ylabel(ylabel)
    np.ravel(axes)[0].legend(fontsize=7)
    fig.suptitle(title)
    fig.tight_layout()
    return ctx.save_figure(fig, filename)


def run(ctx: Context) -> Result:
    """The NCs over every delay and the compensation modes over fewer, in one batch."""
    world = 'empty' if ctx.quick else WORLD
    ncs = ('paper',) if ctx.quick else NC_NAMES
    delays = QUICK_DELAYS if ctx.quick else DELAYS
    own = ControllerConfig().compensation  # the ispace NC's mode: its own runs
    modes = () if ctx.quick else tuple(m for m in COMPENSATIONS if m != own)
    conditions = [{'nc': nc, 'delay_s': d} for nc in ncs for d in delays]
    conditions += [{'nc': 'ispace', 'compensation': m, 'delay_s': d}
                   for m in modes for d in MODE_DELAYS]
    runs = sweep(ctx, conditions, world=world)
    # every run labelled by the mode it ran (the summary's), the NC's own runs too
    mode_runs = [Run({'compensation': r.summary.get('compensation', own),
                      'delay_s': r.condition['delay_s']}, r.seed, r.config, r.summary)
                 for r in runs if r.condition['nc'] == 'ispace'
                 and ('compensation' in r.condition or r.condition['delay_s'] in MODE_DELAYS)]
    nc_runs = [r for r in runs if 'compensation' not in r.condition]
    data = [ctx.write_csv('case2_runs.csv', run_rows(
        runs, compensation=lambda r: r.summary.get('compensation')))]
    claims = [c for nc in ncs for c in _claims(nc, select(nc_runs, nc=nc), delays)]
    figures = [_plot(ctx, nc_runs, 'nc', NC_LABELS, 'fig19_error_vs_delay.png',
                     f'Case 2 ({world}): the three NCs against the network delay')]
    tables = [Table('per NC and delay (mean ± std over seeds)',
                    condition_table(nc_runs, ['nc', 'delay_s']))]
    if mode_runs:
        figures.append(_plot(ctx, mode_runs, 'compensation', {},
                             'fig19_compensation_modes.png',
                             f'Case 2 ({world}): the ispace NC, each compensation mode'))
        tables.append(Table('`ispace`, per compensation mode and delay',
                            condition_table(mode_runs, ['compensation', 'delay_s'])))
    verdicts = []
    for nc in ncs:
        mine = [c for c in claims if c.quantity.startswith(f'`{nc}`')]
        verdicts.append(f'{nc} {sum(bool(c.agrees) for c in mine)}/{len(mine)}')
    worst = {c['compensation']: mean_of(select(g, delay_s=max(MODE_DELAYS)), 'max_error_cm')
             for c, g in groups(mode_runs, ['compensation'])}
    summary = (f'claims met per NC: {", ".join(verdicts)} (at 0.3 s mean <= 1 cm and max < '
               '5 cm; at 1.2 s max <= 20 cm, arriving; max error grows with the delay)')
    if worst:
        summary += '; ispace max error at 1.2 s by mode: ' + ', '.join(
            f'{m} {fmt(v, 1)} cm' for m, v in worst.items())
    return Result(claims=claims, summary=summary, tables=tables, figures=figures, data=data,
                  notes=f"World `{world}`; the delay is the loop's, half on each link, "
                        f'without jitter or loss; time limit {TIME_LIMIT:g} s + '
                        f'{TIME_PER_DELAY:g} s per s of delay (a run that does not arrive '
                        'has no total time, its error is taken up to the limit). The '
                        f'compensation modes run at {", ".join(f"{d:g}" for d in MODE_DELAYS)} s.')


EXPERIMENT = Experiment('case2', 'Fig. 19', 'mean and max error and total time against the '
                        'network delay: the NCs and the compensation modes', run)
