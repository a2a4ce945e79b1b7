"""Fig. 24: a UGV that starts facing against the guidance field backs up, turns and arrives.

Each HPF NC starts on ``empty`` and ``default`` with its heading opposite to the field's
direction at the start (the field its planner solves there,
:func:`~ispace_experiments.common.planner_field`), so the reference point lies
behind it: eq. (11b) then gives v < 0 with omega towards the reference, a reverse turn.
Measured from the ground truth: the distance driven backwards (motion against the
heading), the time until the UGV faces the field (within 90 degrees), arrival, collisions
and the clearance from the true obstacles.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from ispace_bringup.config import RunConfig
from ispace_common.geometry import bilinear
from ispace_sim.world import load_world, world_path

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
    NC_LABELS,
    Run,
    arrivals,
    draw_world,
    planner_field,
    run_rows,
    select,
    trajectory,
)

HPF_NCS = ('ispace', 'paper')
WORLDS = ('empty', 'default')
QUICK_GOAL = (2.0, 1.4)  # [m] on empty: a shorter route
# Backwards motion counts from this speed along the heading [m/s]: below it a UGV turning
# in place (its centre still, up to the sim's contact jitter) is not reversing.
REVERSE_SPEED = 0.01  # [m/s]
REVERSE_MIN = 0.02  # [m]: a run that backed up at least this far reversed
ARROW_EVERY = 0.6  # [s] between heading arrows in the plot
ZOOM_S, ZOOM_EVERY, ZOOM_M = 6.0, 0.2, 0.08  # the zoomed panel: [s] shown, [s] arrows, [m] margin
TIME_LIMIT = 60.0  # [s] of sim time
# Start headings, this far [deg] from exactly opposite to the field: straight behind, the
# reference gives A = 0 (eq. 11b backs up straight until the noise tips the turn); a little
# to the side, a short look-ahead makes |A| large and the tracker turns nearly in place.
OFF_OPPOSITE = (0.0, 20.0)


def field_heading(config: RunConfig) -> float:
    """The direction [rad] of the run's guidance field at its world's start."""
    robot = load_world(world_path(config.world)).robots[0]
    goal = config.goal or robot.goal
    assert goal is not None  # every packaged world's robot has a goal
    field = planner_field(config, world_path(config.world), start=robot.start,
                          goal=(float(goal[0]), float(goal[1])))
    row, col = field.to_cell(robot.start[0], robot.start[1])
    vx, vy = bilinear(field.vx, row, col), bilinear(field.vy, row, col)
    return math.atan2(vy, vx)


def reversal_figures(tr: dict[str, np.ndarray], field_heading: float) -> dict[str, Any]:
    """Backwards distance [m], the time [s] until the UGV faces the field, from ground truth.

    :param field_heading: the field's direction at the start [rad] (the turn's target).
    """
    if not tr or len(tr['t']) < 2:
        return {'reversed_m': 0.0, 'turned_s': None}
    dt = np.diff(tr['t'])
    step = np.stack([np.diff(tr['x']), np.diff(tr['y'])], axis=1)
    heading = np.stack([np.cos(tr['theta'][:-1]), np.sin(tr['theta'][:-1])], axis=1)
    along = (step * heading).sum(axis=1)  # [m] of motion along the heading, each sample
    backwards = along < -REVERSE_SPEED * dt
    off = np.abs(np.angle(np.exp(1j * (tr['theta'] - field_heading))))
    faced = np.flatnonzero(off < math.pi / 2)
    return {'reversed_m': round(max(0.0, float(-along[backwards].sum())), 4),
            'turned_s': round(float(tr['t'][faced[0]] - tr['t'][0]), 2) if len(faced) else None}


def _draw_runs(ax: Any, runs: list[Run], world: str, ncs: tuple[str, ...], *,
               every_s: float, until_s: float | None = None) -> None:
    """The first seed's trajectory of each NC from the straight start, heading arrows."""
    for i, nc in enumerate(ncs):
        shown = select(runs, world=world, nc=nc, off_deg=OFF_OPPOSITE[0])
        tr = trajectory(shown[0]) if shown else {}
        if not tr:
            continue
        keep = slice(None) if until_s is None else tr['t'] - tr['t'][0] <= until_s
        t, x, y, th = (tr[k][keep] for k in ('t', 'x', 'y', 'theta'))
        colour = f'C{i}'
        ax.plot(x, y, color=colour, lw=1.2,
                label=f'{NC_LABELS.get(nc, nc)}: {shown[0].summary["reason"]}')
        every = max(1, round(every_s / max(1e-6, float(np.median(np.diff(t))))))
        idx = np.arange(0, len(t), every)
        ax.quiver(x[idx], y[idx], np.cos(th[idx]), np.sin(th[idx]), color=colour,
                  angles='xy', scale_units='xy', scale=8.0 if until_s is None else 20.0,
                  width=0.005)


def _plot(ctx: Context, runs: list[Run], worlds: tuple[str, ...], ncs: tuple[str, ...]) -> str:
    """Fig. 24: the trajectories with heading arrows per world, and their first seconds."""
    fig, axes = figure_axes(2, len(worlds), width=4.8, height=4.0)
    grid = np.asarray(axes, dtype=object).reshape(2, len(worlds))
    for j, world in enumerate(worlds):
        top, zoom = grid[0, j], grid[1, j]
        draw_world(top, world)
        _draw_runs(top, runs, world, ncs, every_s=ARROW_EVERY)
        here = select(runs, world=world)
        if here:
            top.plot(*here[0].summary['goal'], 'k*', ms=9)
            draw_world(zoom, world)
            _draw_runs(zoom, runs, world, ncs, every_s=ZOOM_EVERY, until_s=ZOOM_S)
            pts = np.concatenate([np.stack([tr['x'], tr['y']], axis=1)[
                tr['t'] - tr['t'][0] <= ZOOM_S] for r in here if (tr := trajectory(r))])
            mid = (pts.min(axis=0) + pts.max(axis=0)) / 2
            half = max(float((pts.max(axis=0) - pts.min(axis=0)).max()) / 2 + ZOOM_M, ZOOM_M)
            zoom.set_xlim(mid[0] - half, mid[0] + half)
            zoom.set_ylim(mid[1] - half, mid[1] + half)
            zoom.set_title(f'{world}: the first {ZOOM_S:g} s (arrows every {ZOOM_EVERY:g} s)',
                           fontsize=9)
        top.set_title(f'{world}: start facing against the field')
        top.legend(fontsize=6, loc='upper left')
    fig.suptitle('Direction reversal (arrows: the UGV heading every '
                 f'{ARROW_EVERY:g} s, first seed)')
    return ctx.save_figure(fig, 'fig24_reversal.png')


def _configs(ctx: Context, worlds: tuple[str, ...], ncs: tuple[str, ...],
             offsets: tuple[float, ...]) -> tuple[list[tuple[dict[str, Any], int]],
                                                  list[RunConfig], list[float]]:
    """Each (world, NC, offset) per seed: keys, run configurations, the field's heading."""
    keys, configs, headings = [], [], []
    for world in worlds:
        for nc in ncs:
            base = RunConfig(world=world, nc=nc,
                             goal=QUICK_GOAL if ctx.quick and world == 'empty' else None)
            along = field_heading(base)
            robot = load_world(world_path(world)).robots[0]
            for off in offsets:
                away = math.remainder(along + math.pi - math.radians(off), 2 * math.pi)
                for seed in ctx.seeds:
                    keys.append(({'world': world, 'nc': nc, 'off_deg': off}, seed))
                    headings.append(along)
                    configs.append(ctx.config(
                        f'{world}_{nc}_off{off:g}_s{seed}', seed=seed, world=world, nc=nc,
                        goal=base.goal, time_limit=TIME_LIMIT,
                        start=(robot.start[0], robot.start[1], away)))
    return keys, configs, headings


def _claim(nc: str, off: float, mine: list[tuple[Run, dict[str, Any]]]) -> Claim:
    """Whether every run of an NC from this start backed up, arrived and touched nothing."""
    arrived = arrivals(r for r, _ in mine)
    hits = sum(int(r.summary.get('collisions') or 0) for r, _ in mine)
    backed = sum(e['reversed_m'] >= REVERSE_MIN for _, e in mine)
    least = min(e['reversed_m'] for _, e in mine)
    where = 'straight against the field' if off == 0 else f'{off:g} deg off opposite'
    return Claim(
        quantity=f'`{nc}`, start {where}: reverses, turns and arrives',
        ours=(f'{backed}/{len(mine)} backed up >= {100 * REVERSE_MIN:.0f} cm (least '
              f'{100 * least:.1f} cm), {arrived}/{len(mine)} arrived, {hits} collisions'),
        paper='drives in reverse, turns around, keeps off the obstacles, reaches the goal',
        figure='Fig. 24', agrees=backed == len(mine) and arrived == len(mine) and hits == 0)


def run(ctx: Context) -> Result:
    """Each HPF NC from starts facing against its field; the claim: reverse, turn, arrive."""
    worlds = ('empty',) if ctx.quick else WORLDS
    ncs = ('paper',) if ctx.quick else HPF_NCS
    offsets = OFF_OPPOSITE[:1] if ctx.quick else OFF_OPPOSITE
    keys, configs, headings = _configs(ctx, worlds, ncs, offsets)
    summaries = ctx.runs(configs)
    runs = [Run(c, seed, config, s)
            for (c, seed), config, s in zip(keys, configs, summaries, strict=True)]
    extra = [reversal_figures(trajectory(r), h) for r, h in zip(runs, headings, strict=True)]
    rows = run_rows(runs)
    for row, e, cfg in zip(rows, extra, configs, strict=True):
        row.update(e, start_heading_rad=round(cfg.start[2] if cfg.start else 0.0, 3))
    data = ctx.write_csv('reversal.csv', rows)
    table, claims = [], []
    for nc in ncs:
        for off in offsets:
            mine = [(r, e) for r, e in zip(runs, extra, strict=True)
                    if r.condition['nc'] == nc and r.condition['off_deg'] == off]
            claims.append(_claim(nc, off, mine))
            for world in worlds:
                here = [(r, e) for r, e in mine if r.condition['world'] == world]
                table.append({
                    'nc': nc, 'start off opposite [deg]': off, 'world': world,
                    'arrived': f'{arrivals(r for r, _ in here)}/{len(here)}',
                    'reversed [cm]': mean_spread(100 * e['reversed_m'] for _, e in here),
                    'faces the field after [s]': mean_spread(
                        e['turned_s'] for _, e in here if e['turned_s'] is not None),
                    'total time [s]': mean_spread(r.value('total_time_s') for r, _ in here),
                    'collisions': sum(int(r.summary.get('collisions') or 0) for r, _ in here),
                    'min clearance [cm]': mean_spread(r.value('min_clearance_cm')
                                                      for r, _ in here)})
    straight = [c for c in claims if 'straight' in c.quantity]
    good = [c.quantity.split('`')[1] for c in straight if c.agrees]
    summary = (f'from a start straight against the field, {len(good)} of {len(ncs)} HPF NCs '
               f'({", ".join(good) or "none"}) back up, turn and arrive without a collision')
    if len(offsets) > 1:
        side = [c for c in claims if 'straight' not in c.quantity]
        summary += ('; turned a little to the side, ' + (
            'they do so too' if all(c.agrees for c in side) else
            'they turn nearly in place instead of backing up'))
    notes = ("Start: the world's start position (jittered per seed) with the heading "
             "opposite to the field the NC's planner solves there, or turned by "
             f'{", ".join(f"{o:g}" for o in offsets[1:]) or "-"} deg from it. Straight '
             'behind, the reference gives A = 0: eq. (11b) backs up straight until the noise '
             'tips the turn. On `default` the UGV faces the wall 0.33 m ahead. Reversed: '
             f'ground-truth motion against the heading faster than {100 * REVERSE_SPEED:.0f} '
             'cm/s, summed.')
    return Result(claims=claims, summary=summary, tables=[Table('per NC, start and world',
                                                                 table)],
                  figures=[_plot(ctx, runs, worlds, ncs)], data=[data], notes=notes)


EXPERIMENT = Experiment('reversal', 'Fig. 24',
                        'a UGV facing against the field backs up, turns and arrives', run)
