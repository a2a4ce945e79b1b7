"""Figs. 22, 23: max and mean error and total time against the delay, HPF against FM.

HPF in goal-seeking mode (the ``paper`` NC: edge detection, the harmonic field, the
tracker's reference from the field) against fast marching in path-tracking mode (the
``baseline`` NC: template matching, the FM path, the reference d0 along it); both with the
paper's tracker, GSM and plain Twists, so the NCs differ only in what the paper compares.
The claim: HPF is less susceptible to the delay (lower max and mean error at every delay
of 0.3 s and more, and a total time that grows less).
"""

from __future__ import annotations

import math

import numpy as np
from ispace_bringup.nc import nc_profile

from ispace_experiments.base import (
    Claim,
    Context,
    Experiment,
    Result,
    Table,
    figure_axes,
)
from ispace_experiments.common import (
    TIME_LIMIT,
    TIME_PER_DELAY,
    Run,
    arrivals,
    condition_table,
    fmt,
    mean_of,
    plot_against_delay,
    run_rows,
    select,
    sweep,
)

WORLD = 'cluttered'  # the most turns around obstacles (Case 2's world is `default`)
DELAYS = (0.0, 0.3, 0.6, 0.9, 1.2)  # [s]
QUICK_DELAYS = (0.3,)
FROM_DELAY = 0.3  # [s] the claim holds at every delay from this one
HPF, FM = 'paper', 'baseline'
LABELS = {HPF: 'HPF, goal seeking (--nc paper)', FM: 'FM, path tracking (--nc baseline)'}


def _arrived(runs: list[Run], nc: str, delay: float) -> int:
    return arrivals(select(runs, nc=nc, delay_s=delay))


def _lower_claim(runs: list[Run], delays: tuple[float, ...], metric: str,
                 name: str) -> Claim:
    """HPF's ``metric`` below FM's at every delay from FROM_DELAY (means over seeds).

    A delay where HPF arrives in fewer runs than FM counts against HPF whatever its error
    (the error of a run that stopped short covers only part of the way).
    """
    checked = [d for d in delays if d >= FROM_DELAY]
    pairs = {d: (mean_of(select(runs, nc=HPF, delay_s=d), metric),
                 mean_of(select(runs, nc=FM, delay_s=d), metric)) for d in checked}
    comparable = {d: p for d, p in pairs.items() if all(math.isfinite(v) for v in p)}
    misses = [d for d, (h, f) in comparable.items()
              if not h < f or _arrived(runs, HPF, d) < _arrived(runs, FM, d)]
    n = len(select(runs, nc=HPF, delay_s=checked[0])) if checked else 0
    ours = (f'HPF better at {len(comparable) - len(misses)} of {len(comparable)} delays; '
            + '; '.join(f'{d:g} s: {fmt(h)} vs {fmt(f)} (arrived {_arrived(runs, HPF, d)}/{n} '
                        f'vs {_arrived(runs, FM, d)}/{n})' for d, (h, f) in pairs.items()))
    return Claim(f'{name} [cm], HPF vs FM, every delay >= {FROM_DELAY:g} s (and HPF arrives '
                 'as often)', ours, 'HPF lower (less susceptible to delay-induced errors)',
                 'Fig. 22', bool(not misses) if comparable else None)


def _time_claim(runs: list[Run], delays: tuple[float, ...]) -> Claim:
    """HPF's total time grows less with the delay than FM's, at every delay FM arrives.

    The growth is over each NC's own time without the first delay; a delay where FM
    arrives (every seed) and HPF does not counts against HPF.
    """
    def time(nc: str, d: float) -> float:
        mine = select(runs, nc=nc, delay_s=d)
        return mean_of(mine, 'total_time_s') if _arrived(runs, nc, d) == len(mine) \
            else math.nan

    lo = delays[0]
    checked = [d for d in delays[1:] if math.isfinite(time(FM, d))]
    wins = [d for d in checked if time(HPF, d) - time(HPF, lo) < time(FM, d) - time(FM, lo)]
    ours = (f'HPF grows less at {len(wins)} of {len(checked)} delays where FM arrives; '
            + '; '.join(f'{d:g} s: {fmt(time(HPF, d), 1)} vs {fmt(time(FM, d), 1)} s'
                        for d in delays))
    comparable = bool(checked) and math.isfinite(time(HPF, lo)) and math.isfinite(time(FM, lo))
    return Claim(f'total time [s] (HPF vs FM) and its growth over the {lo:g} s time', ours,
                 'HPF grows less', 'Fig. 23', len(wins) == len(checked) if comparable else None)


def _growth_note(runs: list[Run], delays: tuple[float, ...]) -> str:
    """Where the gap between the NCs comes from: each NC's max error without and with delay.

    A gap that is there at the first delay already is the tracker's, not the delay's.
    """
    if len(delays) < 2:
        return ''
    lo, hi = delays[0], delays[-1]
    err = {(nc, d): mean_of(select(runs, nc=nc, delay_s=d), 'max_error_cm')
           for nc in (HPF, FM) for d in (lo, hi)}
    dmax = {nc: nc_profile(nc).params['control']['dmax'] for nc in (HPF, FM)}
    return (f' Max error from {lo:g} s to {hi:g} s of delay: HPF {fmt(err[HPF, lo])} -> '
            f'{fmt(err[HPF, hi])} cm, FM {fmt(err[FM, lo])} -> {fmt(err[FM, hi])} cm: where '
            "the two differ as much without delay, the gap is the trackers' (the paper's "
            f'tracker looks up to d_max = {dmax[HPF]:g} m ahead along the field and cuts its '
            f"bends; the baseline's {dmax[FM]:g} m along its stored path), not the delay's; "
            'GSM keeps both flat against the delay and pays in total time (Fig. 23).')


def _plots(ctx: Context, runs: list[Run], world: str) -> list[str]:
    """Fig. 22 (max and mean error against the delay) and Fig. 23 (total time)."""
    fig, axes = figure_axes(1, 2, width=4.6, height=3.4)
    for ax, (metric, ylabel) in zip(np.ravel(axes), (('max_error_cm', 'max distance error [cm]'),
                                                   ('mean_error_cm',
                                                    'mean distance error [cm]')), strict=True):
        plot_against_delay(ax, runs, metric, line='nc', labels=LABELS)
        ax.set_ylabel(ylabel)
    np.ravel(axes)[0].legend(fontsize=7)
    fig.suptitle(f'Max and mean distance error against the delay, FM vs HPF ({world})')
    fig.tight_layout()
    names = [ctx.save_figure(fig, 'fig22_error_vs_delay.png')]
    fig, ax = figure_axes(width=4.6, height=3.4)
    plot_against_delay(ax, runs, 'total_time_s', line='nc', labels=LABELS)
    ax.set_ylabel('total time [s] (arrived runs)')
    ax.legend(fontsize=7)
    ax.set_title(f'Total time against the delay, FM vs HPF ({world})')
    fig.tight_layout()
    names.append(ctx.save_figure(fig, 'fig23_time_vs_delay.png'))
    return names


def run(ctx: Context) -> Result:
    """HPF (``paper``) and FM (``baseline``) at each delay and seed."""
    world = 'empty' if ctx.quick else WORLD
    delays = QUICK_DELAYS if ctx.quick else DELAYS
    runs = sweep(ctx, [{'nc': nc, 'delay_s': d} for nc in (HPF, FM) for d in delays],
                 world=world)
    data = [ctx.write_csv('fm_vs_hpf_runs.csv', run_rows(runs))]
    claims = [_lower_claim(runs, delays, 'max_error_cm', 'max error'),
              _lower_claim(runs, delays, 'mean_error_cm', 'mean error')]
    if len(delays) > 1:
        claims.append(_time_claim(runs, delays))
    met = sum(bool(c.agrees) for c in claims)
    why = _growth_note(runs, delays)
    summary = (f'{met} of {len(claims)} claims met on `{world}`: HPF goal seeking against FM '
               f'path tracking on max error, mean error (every delay >= {FROM_DELAY:g} s)'
               + (' and total time growth' if len(claims) > 2 else ''))
    return Result(claims=claims, summary=summary,
                  tables=[Table('per NC and delay (mean ± std over seeds)',
                                condition_table(runs, ['nc', 'delay_s']))],
                  figures=_plots(ctx, runs, world), data=data,
                  notes=f"World `{world}`; the delay is the loop's, half on each link; time "
                        f"limit {TIME_LIMIT:g} s + {TIME_PER_DELAY:g} s per s of delay. Both "
                        "NCs use the paper's tracker and GSM "
                        "with plain Twists. The error is to each NC's own ideal path (HPF: "
                        "the path down the first frame's field; FM: its first plan)." + why)


EXPERIMENT = Experiment('fm-vs-hpf', 'Figs. 22, 23', 'max and mean error and total time '
                        'against the delay: HPF goal seeking vs FM path tracking', run)
