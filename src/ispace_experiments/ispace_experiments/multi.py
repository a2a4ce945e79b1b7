"""Figs. 27 to 29: several UGVs in one workspace, each steered by its own NC.

Fig. 27: the scenario worlds (a swap, antipodal circles, a crossing, one gap for two), every
NC seeing every other UGV as edges; their trajectories. Fig. 28: the ``fig28`` world's five
UGVs with full awareness, the least distance D_M between robot centres against time.
Fig. 29: the same world, each NC aware only of its nearest neighbour: ``sensing_radius``
keeps the other UGVs within it of its own in its edge map, chosen from the Fig. 28 runs as
the radius at which a UGV most often has exactly one other within it
(:func:`nearest_only_radius`), so in practice it keeps about the nearest; the runs report
how many others each NC really kept.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ispace_experiments.base import (
    Claim,
    Context,
    Experiment,
    Result,
    Table,
    figure_axes,
    mean_spread,
)
from ispace_experiments.common import (
    TIME_LIMIT,
    Run,
    draw_world,
    fmt,
    read_csv_columns,
)
from ispace_experiments.traffic_schemes import scheme_rows, scheme_runs

FIG27_WORLDS = ('antipodal2', 'antipodal4', 'antipodal5', 'crossing', 'corridor2')
FIG27_QUICK = ('crossing',)
FIG28_WORLD = 'fig28'
SAFE_GAP = 0.05  # [m] the least room between two bodies the claims call safe
# The sensing radii [m] nearest_only_radius chooses from.
RADII = np.round(np.arange(0.30, 2.01, 0.05), 2)
# [m] for --quick and when no run has two robots: nearest_only_radius of the full
# experiment's Fig. 28 runs (3 seeds)
FALLBACK_RADIUS = 1.25
# [s of sim time] --quick's runs: a smoke test of the files within ~30 s wall (five UGVs
# run at 0.3 to 1.2x real time on two busy cores, and take 30 to 40 s to arrive on fig28)
QUICK_LIMIT = 4.0
SERIES_STEP = 10  # every 10th D_M sample (50 Hz) in the CSV: 5 Hz
COUNTS = ('robot_collisions', 'obstacle_collisions', 'stalls')

NOTES = ("Fig. 29's sensing radius ({radius:g} m) is the one at which, over the Fig. 28 "
         'runs, a UGV most often has exactly one other UGV within it (searched {low:g} '
         'to {high:g} m); the second table shows how many others the NCs then kept. '
         'Safe: the least distance between robot centres D_M >= 2 R + {gap:.0f} cm (R the '
         'body radius). Camera noise and start jitter as in every experiment. The traffic '
         "schemes (`ispace run --traffic`): rules, the planner's swept discs, keep right and "
         'yield (the runs of the figures); filter, the field on the static workspace and the '
         'safety filter on the command; each world and each of its robots alone once per '
         'seed.')
QUICK_NOTE = (' --quick: one seed, runs cut at {limit:g} s of sim time (before the UGVs can '
              'arrive: a test of the files, not of the claims), the fallback radius, no '
              'single-robot runs (so no ratios).')
Paths = dict[str, NDArray[np.float64]]  # robot id -> (N, 2) [m] on a shared time base


def robot_paths(run: Run) -> tuple[NDArray[np.float64], Paths]:
    """Each robot's true path (``<id>/trajectory.csv``) on the first robot's time base [s].

    A robot whose file ends early holds its last position (np.interp holds the ends).
    """
    ids = sorted(run.summary.get('robots') or {})
    tracks = {i: read_csv_columns(run.out / i / 'trajectory.csv') for i in ids}
    tracks = {i: c for i, c in tracks.items() if c and len(c['t'])}
    if not tracks:
        return np.zeros(0), {}
    t = next(iter(tracks.values()))['t']
    return t, {i: np.stack([np.interp(t, c['t'], c['x']), np.interp(t, c['t'], c['y'])], 1)
               for i, c in tracks.items()}


def neighbour_distances(paths: Paths) -> NDArray[np.float64]:
    """Distances [m] to every other robot, shape (robots, samples, robots - 1)."""
    xy = np.stack(list(paths.values()))  # (R, N, 2)
    d = np.linalg.norm(xy[:, None] - xy[None, :], axis=-1)  # (R, R, N)
    n = len(xy)
    others = ~np.eye(n, dtype=bool)
    return np.stack([d[i][others[i]].T for i in range(n)])


def awareness(paths: Paths, radius: float) -> dict[str, float]:
    """How many others a UGV has within ``radius`` [m], over every robot and sample.

    :returns: ``mean_kept`` (others within R), ``share_one`` (exactly one within R),
        ``share_at_most_one`` and ``share_nearest_kept`` (the nearest within R).
    """
    if len(paths) < 2:
        return {'mean_kept': math.nan, 'share_one': math.nan, 'share_at_most_one': math.nan,
                'share_nearest_kept': math.nan}
    d = neighbour_distances(paths)
    kept = (d <= radius).sum(axis=-1)
    return {'mean_kept': float(kept.mean()), 'share_one': float((kept == 1).mean()),
            'share_at_most_one': float((kept <= 1).mean()),
            'share_nearest_kept': float((d.min(axis=-1) <= radius).mean())}


def nearest_only_radius(all_paths: Sequence[Paths],
                        radii: NDArray[np.float64] = RADII) -> float:
    """The radius [m] at which a UGV most often has exactly one other within it.

    Over every robot and sample of ``all_paths`` (runs with full awareness); the smallest
    such radius on a tie; FALLBACK_RADIUS when no run has two robots.
    """
    usable = [p for p in all_paths if len(p) >= 2]
    if not usable:
        return FALLBACK_RADIUS
    d = [neighbour_distances(p) for p in usable]
    share = [np.mean(np.concatenate([((x <= r).sum(axis=-1) == 1).ravel() for x in d]))
             for r in radii]
    return float(radii[int(np.argmax(share))])


def min_distance_series(run: Run) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """D_M against time: ``min_distance.csv``'s first two columns (t [s], D_M [m])."""
    cols = read_csv_columns(run.out / 'min_distance.csv')
    if len(cols) < 2:
        return np.zeros(0), np.zeros(0)
    t, d = list(cols.values())[:2]
    return t, d


def body_radius(run: Run) -> float:
    """The largest body radius [m] of the run's world (0.12 in every scenario world)."""
    from ispace_sim.world import load_world

    world = run.out / 'world.yaml'
    robots = load_world(world if world.exists() else run.condition['world']).robots
    return max(r.body_radius for r in robots)


def run_row(run: Run) -> dict[str, Any]:
    """A run's row of the CSV: condition, seed and the multi-robot summary keys."""
    s = run.summary
    robots = s.get('robots') or {}
    return {**run.condition, 'seed': run.seed, 'robots': len(robots),
            'arrived': sum(bool(r.get('reached')) for r in robots.values()),
            'all_arrived': bool(s.get('all_arrived')), 'makespan_s': s.get('makespan_s'),
            'min_robot_distance_cm': s.get('min_robot_distance_cm'),
            **{k: int(s.get(k) or 0) for k in COUNTS}, 'reason': s.get('reason')}


def robot_rows(runs: Sequence[Run]) -> list[dict[str, Any]]:
    """One row per robot of every run: arrival, time, error, contacts, stalls."""
    keys = ('reached', 'reason', 'total_time_s', 'mean_error_cm', 'max_error_cm',
            'robot_collisions', 'obstacle_collisions', 'min_clearance_cm', 'stalls', 'moved_m')
    return [{**r.condition, 'seed': r.seed, 'robot': rid, **{k: rs.get(k) for k in keys}}
            for r in runs for rid, rs in sorted((r.summary.get('robots') or {}).items())]


def group_figures(runs: Sequence[Run]) -> dict[str, Any]:
    """What a condition's runs add up to (the table's row and the claim's figures)."""
    rows = [run_row(r) for r in runs]
    dm = [float(x['min_robot_distance_cm']) for x in rows
          if x['min_robot_distance_cm'] is not None]
    return {'runs': len(rows), 'all_arrived': sum(x['all_arrived'] for x in rows),
            'robots': sum(x['robots'] for x in rows), 'arrived': sum(x['arrived'] for x in rows),
            'makespan': [x['makespan_s'] for x in rows],
            'dm': dm, **{k: sum(x[k] for x in rows) for k in COUNTS}}


def safe_claim(runs: Sequence[Run], *, quantity: str, paper: str, figure: str,
               extra: str = '') -> Claim:
    """Every run: all UGVs arrived, no contact of any kind, D_M >= 2 R + SAFE_GAP."""
    g = group_figures(runs)
    floor_cm = 100 * (2 * body_radius(runs[0]) + SAFE_GAP) if runs else math.nan
    least = min(g['dm'], default=math.nan)
    agrees = (bool(runs) and g['all_arrived'] == g['runs'] and g['robot_collisions'] == 0
              and g['obstacle_collisions'] == 0 and least >= floor_cm)
    ours = (f"{g['all_arrived']}/{g['runs']} runs all arrived ({g['arrived']}/{g['robots']} "
            f"UGVs), makespan {mean_spread(g['makespan'], digits=1)} s, D_M least "
            f"{fmt(least, 1)} cm (safe: >= {fmt(floor_cm, 0)}), contacts robot-robot "
            f"{g['robot_collisions']}, robot-obstacle {g['obstacle_collisions']}, stalls "
            f"{g['stalls']}{extra}")
    return Claim(quantity=quantity, ours=ours, paper=paper, figure=figure, agrees=agrees)


def condition_rows(runs: Sequence[Run], keys: Sequence[str]) -> list[dict[str, Any]]:
    """One report row per condition: arrivals, makespan, D_M, contacts, stalls."""
    order: dict[tuple[Any, ...], list[Run]] = {}
    for r in runs:
        order.setdefault(tuple(r.condition[k] for k in keys), []).append(r)
    rows = []
    for values, rs in order.items():
        g = group_figures(rs)
        rows.append({**dict(zip(keys, values, strict=True)),
                     'all arrived': f"{g['all_arrived']}/{g['runs']}",
                     'UGVs arrived': f"{g['arrived']}/{g['robots']}",
                     'makespan [s]': mean_spread(g['makespan'], digits=1),
                     'D_M [cm]': mean_spread(g['dm'], digits=1),
                     'robot-robot': g['robot_collisions'],
                     'robot-obstacle': g['obstacle_collisions'], 'stalls': g['stalls']})
    return rows


def plot_paths(ax: Any, run: Run) -> None:
    """The run's world, each UGV's path, its start S and its target T."""
    world = run.out / 'world.yaml'
    draw_world(ax, str(world) if world.exists() else run.condition['world'])
    _, paths = robot_paths(run)
    robots = run.summary.get('robots') or {}
    for k, rid in enumerate(sorted(robots)):
        colour = f'C{k}'
        if rid in paths:
            ax.plot(paths[rid][:, 0], paths[rid][:, 1], color=colour, lw=1.2, label=rid)
        info = robots[rid]
        if info.get('start'):
            ax.plot(*info['start'][:2], 'o', color=colour, ms=5)
            ax.annotate('S', info['start'][:2], fontsize=7, xytext=(3, 3),
                        textcoords='offset points')
        if info.get('goal'):
            ax.plot(*info['goal'][:2], 'x', color=colour, ms=6)
            ax.annotate('T', info['goal'][:2], fontsize=7, xytext=(3, 3),
                        textcoords='offset points')
    ok = 'all arrived' if run.summary.get('all_arrived') else 'not all arrived'
    ax.set_title(f"{run.condition['world']}, seed {run.seed}: {ok}", fontsize=9)
    ax.legend(fontsize=6, loc='upper left', bbox_to_anchor=(1.0, 1.0))


def plot_min_distance(ax: Any, runs: Sequence[Run]) -> None:
    """D_M against time for each run, with the contact line 2 R and the safe line."""
    for j, run in enumerate(runs):
        t, d = min_distance_series(run)
        if len(t):
            ax.plot(t, 100 * d, lw=1.0, alpha=1.0 if j == 0 else 0.5, label=f'seed {run.seed}')
    if runs:
        contact = 200 * body_radius(runs[0])
        ax.axhline(contact, color='r', lw=0.8, ls='--', label='contact (2 R)')
        ax.axhline(contact + 100 * SAFE_GAP, color='orange', lw=0.8, ls=':',
                   label=f'2 R + {100 * SAFE_GAP:.0f} cm')
    ax.set_xlabel('time [s]')
    ax.set_ylabel('D_M [cm]')
    ax.set_ylim(bottom=0.0)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)


def figure_27(ctx: Context, runs: Sequence[Run]) -> str:
    """One panel per world: the first seed's trajectories."""
    worlds = list(dict.fromkeys(r.condition['world'] for r in runs))
    cols = min(3, len(worlds))
    fig, axes = figure_axes((len(worlds) + cols - 1) // cols, cols, width=4.2, height=3.4)
    axes = np.atleast_1d(np.asarray(axes)).ravel()
    for ax, world in zip(axes, worlds, strict=False):
        plot_paths(ax, next(r for r in runs if r.condition['world'] == world))
    for ax in axes[len(worlds):]:
        ax.axis('off')
    fig.suptitle('Fig. 27: each UGV with its own NC (first seed)', y=1.0)
    fig.tight_layout()
    return ctx.save_figure(fig, 'fig27_trajectories.png')


def figure_dm(ctx: Context, runs: Sequence[Run], *, title: str, filename: str) -> str:
    """The first seed's trajectories beside D_M against time of every seed."""
    fig, axes = figure_axes(1, 2, width=5.0, height=3.8)
    left, right = np.asarray(axes).ravel()
    if runs:
        plot_paths(left, runs[0])
    plot_min_distance(right, runs)
    fig.suptitle(title, y=1.0)
    fig.tight_layout()
    return ctx.save_figure(fig, filename)


def dm_rows(runs: Sequence[Run]) -> list[dict[str, Any]]:
    """The D_M samples of every run (5 Hz), for the CSV."""
    rows = []
    for run in runs:
        t, d = min_distance_series(run)
        rows += [{**run.condition, 'seed': run.seed, 't_s': round(float(a), 3),
                  'd_m_cm': round(100 * float(b), 2)}
                 for a, b in zip(t[::SERIES_STEP], d[::SERIES_STEP], strict=True)]
    return rows


def _batch(ctx: Context, conditions: Sequence[Mapping[str, Any]]) -> list[Run]:
    """Every condition once per seed (``sensing_radius`` from the condition)."""
    limit = QUICK_LIMIT if ctx.quick else TIME_LIMIT
    pairs = [(c, seed) for c in conditions for seed in ctx.seeds]
    configs = [ctx.config(f"{c['world']}_{c['awareness']}_s{seed}", seed=seed,
                          world=c['world'], sensing_radius=float(c.get('radius_m', 0.0)),
                          time_limit=limit) for c, seed in pairs]
    summaries = ctx.runs(configs)
    return [Run(c, seed, cfg, s)
            for (c, seed), cfg, s in zip(pairs, configs, summaries, strict=True)]


def run(ctx: Context) -> Result:
    """Fig. 27's worlds and Fig. 28 in one batch, then Fig. 29 with R from Fig. 28's runs.

    ``--quick``: one batch, Fig. 29 at FALLBACK_RADIUS, every run cut at QUICK_LIMIT.
    """
    worlds = FIG27_QUICK if ctx.quick else FIG27_WORLDS
    nearest = {'figure': 'Fig. 29', 'world': FIG28_WORLD, 'awareness': 'nearest',
               'radius_m': FALLBACK_RADIUS}
    full = {'awareness': 'all', 'radius_m': 0.0}
    first = _batch(ctx, [{'figure': 'Fig. 28', 'world': FIG28_WORLD, **full},
                         *([nearest] if ctx.quick else []),
                         *({'figure': 'Fig. 27', 'world': w, **full} for w in worlds)])
    fig27 = [r for r in first if r.condition['figure'] == 'Fig. 27']
    # the schemes side by side: the full-awareness runs above are rules' (the default)
    fleets, alone = scheme_runs(ctx, [*worlds, *([] if ctx.quick else [FIG28_WORLD])],
                                limit=QUICK_LIMIT if ctx.quick else TIME_LIMIT,
                                reuse=[r for r in first if r.condition['figure'] != 'Fig. 29'],
                                alone=not ctx.quick)
    fig28 = [r for r in first if r.condition['figure'] == 'Fig. 28']
    if ctx.quick:
        radius = FALLBACK_RADIUS
        fig29 = [r for r in first if r.condition['figure'] == 'Fig. 29']
    else:
        radius = nearest_only_radius([robot_paths(r)[1] for r in fig28])
        fig29 = _batch(ctx, [{**nearest, 'radius_m': radius}])
    runs = [*fig27, *fig28, *fig29]
    kept = [awareness(robot_paths(r)[1], radius) for r in fig29]
    kept_full = [awareness(robot_paths(r)[1], radius) for r in fig28]

    def share(rows: list[dict[str, float]], key: str) -> str:
        return mean_spread((100 * x[key] for x in rows), digits=0)

    aware_rows = [{'runs': name, 'sensing radius [m]': radius, 'others within': mean_spread(
                       (x['mean_kept'] for x in rows), digits=2),
                   'exactly one [%]': share(rows, 'share_one'),
                   'at most one [%]': share(rows, 'share_at_most_one'),
                   'nearest kept [%]': share(rows, 'share_nearest_kept')}
                  for name, rows in (('Fig. 28 (full awareness)', kept_full),
                                     ('Fig. 29 (the sensing radius)', kept))]
    ms_full = [r.value('makespan_s') for r in fig28]
    ms_nn = [r.value('makespan_s') for r in fig29]
    ratio = (np.nanmean(ms_nn) / np.nanmean(ms_full)
             if np.isfinite(ms_full).any() and np.isfinite(ms_nn).any() else math.nan)
    claims = [safe_claim([r for r in fig27 if r.condition['world'] == w],
                         quantity=f'`{w}`: every UGV arrives safely, NCs unaware of each other '
                                  'but through the edge map', figure='Fig. 27',
                         paper='the NCs act independently yet collectively enable each UGV '
                               'to safely proceed to its target') for w in worlds]
    claims.append(safe_claim(fig28, quantity='`fig28`, five UGVs, full awareness: every UGV '
                             'arrives, D_M stays safe', figure='Fig. 28',
                             paper='a safe trajectory for each robot to its target (D_M '
                                   'plotted over time)'))
    claims.append(safe_claim(fig29, quantity=f'`fig28`, each NC aware of its nearest '
                             f'neighbour only (sensing radius {radius:g} m)', figure='Fig. 29',
                             paper='the group kept functioning normally as if nothing happened',
                             extra=f'; makespan {fmt(ratio)}x full awareness'))
    data = [ctx.write_csv('multi_runs.csv', [run_row(r) for r in runs]),
            ctx.write_csv('multi_robots.csv', robot_rows(runs)),
            ctx.write_csv('multi_min_distance.csv', dm_rows(runs)),
            ctx.write_csv('multi_traffic_schemes.csv', scheme_rows(fleets, alone))]
    figures = [figure_27(ctx, fig27),
               figure_dm(ctx, fig28, title='Fig. 28: five UGVs, full awareness',
                         filename='fig28_min_distance.png'),
               figure_dm(ctx, fig29, title=f'Fig. 29: nearest neighbour only ({radius:g} m)',
                         filename='fig29_nearest_neighbour.png')]
    ok = sum(bool(c.agrees) for c in claims)
    summary = (f'{ok} of {len(claims)} scenarios ({len(runs)} runs) bring every UGV to its '
               f'target with no contact and D_M >= 2 R + {100 * SAFE_GAP:.0f} cm; D_M least '
               f"{fmt(min(group_figures(fig28)['dm'], default=math.nan), 1)} cm with full "
               f"awareness, {fmt(min(group_figures(fig29)['dm'], default=math.nan), 1)} cm "
               'with the nearest neighbour only'
               + (f' (makespan {fmt(ratio)}x)' if math.isfinite(ratio) else ''))
    return Result(claims=claims, summary=summary, figures=figures, data=data,
                  tables=[Table('per scenario (mean ± std over seeds)',
                                condition_rows(runs, ['figure', 'world', 'awareness'])),
                          Table('what each NC kept of the others (every robot and sample)',
                                aware_rows),
                          Table('the traffic schemes side by side (makespan over the longest '
                                'single-robot run of the seed)', scheme_rows(fleets, alone))],
                  notes=NOTES.format(radius=radius, low=RADII[0], high=RADII[-1],
                                     gap=100 * SAFE_GAP)
                  + (QUICK_NOTE.format(limit=QUICK_LIMIT) if ctx.quick else ''))


EXPERIMENT = Experiment('multi', 'Figs. 27-29', 'several UGVs, each with its own NC: '
                        'arrival, contacts and D_M', run)
