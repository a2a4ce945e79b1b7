"""Fig. 17: pushed off its path near an obstacle corner, goal seeking against path tracking.

The paper's argument for a guidance field over a stored path (Sec. V.D(1)): a UGV off its
path is steered back by a path tracker toward a reference point on the old path, a curve
that may cut the corner of the obstacle it was passing; a goal seeker takes its reference
from the field where it is, which points away from the obstacle. Here the simulator shoves
the UGV sideways (a world's ``shoves``: ``ispace_sim.world.Shove``) at places where the
baseline's own path (planned once, before the UGV moves) passes an obstacle closest: a
little before each such corner, toward the obstacle. Every NC gets the same shoves at the
same places; the runs without shoves are the reference. Measured from the ground truth:
arrival, collisions, the least clearance from the true obstacles, and how many shoves
happened (a jump of the ground truth between two samples).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from ispace_evaluation.metrics import obstacle_distance
from ispace_sim.world import World, load_world, world_path
from numpy.typing import NDArray

from ispace_experiments.base import Claim, Context, Experiment, Result, Table, figure_axes
from ispace_experiments.base import mean_spread as spread
from ispace_experiments.common import (
    NC_LABELS,
    Run,
    arrivals,
    draw_world,
    run_rows,
    select,
    trajectory,
)

GOAL_SEEKING, PATH_TRACKING = 'paper', 'baseline'
NCS = (GOAL_SEEKING, PATH_TRACKING, 'baseline-replan')
QUICK_NCS = (GOAL_SEEKING, PATH_TRACKING)
WORLDS = ('default', 'cluttered')
QUICK_WORLDS = ('default',)
# The shoves of a run: which way from the obstacle of each pass, and how far [m] (5 to 20 cm).
SHOVES = (('toward', 0.08), ('toward', 0.15), ('away', 0.15))
QUICK_SHOVES = (('toward', 0.12),)
WAYS = {'toward': 'toward', 'away': 'away from'}  # in the report's words
PLACES = 3  # shoves per run, at the path's closest passes by an obstacle
LEAD = 0.3  # [m] of path before the closest pass: where the shove happens
SPACING = 0.6  # [m] of path at least between two places
NEAR = 0.45  # [m] a pass farther than this from every obstacle is no corner to cut
GAP = 0.03  # [m] a shove leaves the body at least this far from the obstacle
MIN_SHOVE = 0.03  # [m] a place with less room than this is not shoved
TIME_LIMIT = 60.0  # [s] of sim time
# A jump of the ground truth longer than this between two samples is a shove [m] (at 50 Hz
# the UGV drives at most 6 mm a sample).
JUMP = 0.03


def path_length(path: NDArray[np.float64]) -> NDArray[np.float64]:
    """The arc length [m] along ``path`` (N, 2) at each of its points."""
    step = np.hypot(*np.diff(path, axis=0).T) if len(path) > 1 else np.zeros(0)
    return np.concatenate([[0.0], np.cumsum(step)])


def shove_places(path: NDArray[np.float64], world: World, *, size: float,
                 toward: bool = True, count: int = PLACES) -> list[dict[str, Any]]:
    """Where and which way to shove a UGV off ``path``: before its closest passes.

    The path's points are ranked by their distance to the nearest obstacle (the walls
    left out: a corner to cut is an obstacle's); the closest pass under ``NEAR`` (with
    ``LEAD`` of path before it) is taken, then the next one at least ``SPACING`` of path
    from those taken, up to ``count``. Each shove is ``LEAD`` of path before its pass,
    toward the side the nearer obstacle lies on (or away from it).

    :param size: the shove [m] (> 0; its sign is chosen here); toward the obstacle, less
        where it would bring the body within ``GAP`` of it (a place with less than
        ``MIN_SHOVE`` of room is left out).
    :param toward: toward the obstacle of the pass, else away from it.
    :returns: the world's ``shoves`` entries, in path order (``at``, ``left``).
    """
    if len(path) < 3:
        return []
    radius = world.robots[0].body_radius
    clear = obstacle_distance(path, world, walls=False)
    s = path_length(path)
    taken: list[int] = []
    for i in np.argsort(clear, kind='stable'):
        if clear[i] > NEAR or len(taken) == count:
            break
        if s[i] >= LEAD + 0.05 and all(abs(s[i] - s[j]) >= SPACING for j in taken):
            taken.append(int(i))
    out = []
    for i in sorted(taken):
        k = int(np.searchsorted(s, s[i] - LEAD))
        at = path[k]
        ahead = path[min(k + 1, len(path) - 1)] - path[max(k - 1, 0)]
        heading = ahead / max(float(np.hypot(*ahead)), 1e-9)
        left = np.array([-heading[1], heading[0]])
        probe = 0.05  # [m] which side is nearer the obstacle of this pass
        d_left, d_right = obstacle_distance(np.array([at + probe * left, at - probe * left]),
                                            world, walls=False)
        # toward the obstacle, but never closer to it than GAP
        room = float(obstacle_distance(at[None], world, walls=False)[0]) - radius - GAP
        moved = min(size, room) if toward else size
        side = 1.0 if (d_left < d_right) == toward else -1.0
        if moved >= MIN_SHOVE:
            out.append({'at': [round(float(at[0]), 4), round(float(at[1]), 4)],
                        'left': round(side * moved, 4)})
    return out


def shoved_world(name: str, shoves: list[dict[str, Any]], folder: Path) -> Path:
    """A copy of packaged world ``name`` whose first robot gets ``shoves``, in ``folder``."""
    doc = yaml.safe_load(world_path(name).read_text())
    doc['robots'][0]['shoves'] = shoves
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f'{name}.yaml'
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


def shoves_seen(tr: dict[str, NDArray[np.float64]]) -> int:
    """How many shoves a trajectory shows: jumps longer than ``JUMP`` between samples."""
    if not tr or len(tr['x']) < 2:
        return 0
    return int((np.hypot(np.diff(tr['x']), np.diff(tr['y'])) > JUMP).sum())


def _runs(ctx: Context, configs: list[tuple[dict[str, Any], int, Any]]) -> list[Run]:
    summaries = ctx.runs([c for _, _, c in configs])
    return [Run(cond, seed, c, s) for (cond, seed, c), s in zip(configs, summaries,
                                                               strict=True)]


def _plot(ctx: Context, runs: list[Run], worlds: tuple[str, ...], ncs: tuple[str, ...],
          places: dict[tuple[str, str, int, str, float], list[dict[str, Any]]],
          shove: tuple[str, float]) -> str:
    """Per world: each NC's first-seed run without (dotted) and with one shove condition."""
    way, size = shove
    fig, axes = figure_axes(1, len(worlds), width=5.2, height=4.2)
    seed = min(r.seed for r in runs)
    for ax, world in zip(np.ravel(axes), worlds, strict=True):
        draw_world(ax, world)
        for i, nc in enumerate(ncs):
            for cond, style in ((('-', 0), ':'), ((way, round(100 * size)), '-')):
                shown = [r for r in select(runs, world=world, nc=nc, shove=cond[0],
                                           shove_cm=cond[1]) if r.seed == seed]
                tr = trajectory(shown[0]) if shown else {}
                if not tr:
                    continue
                label = (f'{NC_LABELS.get(nc, nc)}, shoved: {shown[0].summary["reason"]}, '
                         f'{shown[0].summary.get("collisions", 0)} collisions'
                         if cond[1] else None)
                ax.plot(tr['x'], tr['y'], style, color=f'C{i}', lw=1.0, label=label)
            for p in places.get((world, nc, seed, way, size), []):
                ax.plot(*p['at'], 'x', color=f'C{i}', ms=7)
        ax.set_title(f'{world}: shoves of {100 * size:.0f} cm {WAYS[way]} the obstacle (x), '
                     'dotted: unshoved', fontsize=8)
        ax.legend(fontsize=6, loc='upper left')
    fig.suptitle('Pushed off the path near an obstacle: goal seeking against path tracking')
    return ctx.save_figure(fig, 'fig17_recovery.png')


def _figures(rs: list[Run], seen: dict[Path, int]) -> dict[str, Any]:
    return {'arrived': f'{arrivals(rs)}/{len(rs)}',
            'collisions': sum(int(r.summary.get('collisions') or 0) for r in rs),
            'min clearance [cm]': spread(r.value('min_clearance_cm') for r in rs),
            'total time [s]': spread((r.value('total_time_s') for r in rs), digits=1),
            'shoves seen': sum(seen[r.out] for r in rs)}


@dataclass(frozen=True)
class Outcome:
    """One NC's runs of one condition: arrivals, collisions, least clearance.

    :param lost: its unshoved runs' mean least clearance minus this condition's [cm]
        (negative: it kept farther from the obstacles when shoved).
    """

    runs: int
    arrived: int
    hits: int
    clearance: float  # [cm] mean least clearance
    lost: float  # [cm]


@dataclass(frozen=True)
class Cell:
    """One world and shove condition: goal seeking's outcome and path tracking's."""

    world: str
    way: str
    cm: int
    seek: Outcome
    track: Outcome

    @property
    def tracking_worse(self) -> bool:
        """More collisions for path tracking, or as many and more clearance lost."""
        return self.track.hits > self.seek.hits or (
            self.track.hits == self.seek.hits and self.track.lost > self.seek.lost)

    @property
    def text(self) -> str:
        """'default toward 8 cm +2.0 / -1.3' (clearance lost, tracking / seeking [cm])."""
        return (f'{self.world} {self.way} {self.cm} cm {self.track.lost:+.1f} / '
                f'{self.seek.lost:+.1f}')


def _outcome(runs: list[Run], plain: list[Run]) -> Outcome:
    def clear(rs: list[Run]) -> float:
        return float(np.nanmean([r.value('min_clearance_cm') for r in rs]))

    return Outcome(runs=len(runs), arrived=arrivals(runs),
                   hits=sum(int(r.summary.get('collisions') or 0) for r in runs),
                   clearance=clear(runs), lost=clear(plain) - clear(runs))


def _shoved_runs(ctx: Context, plain: list[Run],
                 shoves: tuple[tuple[str, float], ...]) -> tuple[list[Run], dict[Any, Any]]:
    """Each plain run again with each shove condition at its own closest passes."""
    places: dict[tuple[str, str, int, str, float], list[dict[str, Any]]] = {}
    configs = []
    for r in plain:  # lockstep: a shoved run drives as its plain run up to a shove
        w, nc = r.condition['world'], r.condition['nc']
        tr = trajectory(r)
        driven = np.stack([tr['x'], tr['y']], axis=1) if tr else np.zeros((0, 2))
        for way, size in shoves:
            key = (w, nc, r.seed, way, size)
            places[key] = shove_places(driven, load_world(w), size=size,
                                       toward=way == 'toward')
            label = f'{w}_{nc}_{way}{round(100 * size)}_s{r.seed}'
            file = shoved_world(w, places[key], ctx.out / 'worlds' / label)
            configs.append(({'world': w, 'nc': nc, 'shove': way,
                             'shove_cm': round(100 * size)}, r.seed,
                            ctx.config(label, seed=r.seed, world=str(file), nc=nc,
                                       time_limit=TIME_LIMIT)))
    return _runs(ctx, configs), places


def run(ctx: Context) -> Result:
    """The NCs without and with shoves; the claims: goal seeking recovers, tracking less well."""
    worlds = QUICK_WORLDS if ctx.quick else WORLDS
    ncs = QUICK_NCS if ctx.quick else NCS
    shoves = QUICK_SHOVES if ctx.quick else SHOVES
    plain = _runs(ctx, [({'world': w, 'nc': nc, 'shove': '-', 'shove_cm': 0}, seed,
                         ctx.config(f'{w}_{nc}_plain_s{seed}', seed=seed, world=w, nc=nc,
                                    time_limit=TIME_LIMIT))
                        for w in worlds for nc in ncs for seed in ctx.seeds])
    pushed, places = _shoved_runs(ctx, plain, shoves)
    runs = plain + pushed
    seen = {r.out: shoves_seen(trajectory(r)) for r in runs}  # each run's file read once
    rows = run_rows(runs, shoves_seen=lambda r: seen[r.out])
    data = ctx.write_csv('recovery.csv', rows)
    conditions = [('-', 0), *((way, round(100 * size)) for way, size in shoves)]
    table = [{'world': w, 'nc': nc, 'shove': way, 'shove [cm]': cm, **_figures(rs, seen)}
             for w in worlds for way, cm in conditions for nc in ncs
             if (rs := select(runs, world=w, nc=nc, shove=way, shove_cm=cm))]
    cells = [Cell(w, way, cm, *(_outcome(select(pushed, world=w, nc=nc, shove=way,
                                                shove_cm=cm), select(plain, world=w, nc=nc))
                                   for nc in (GOAL_SEEKING, PATH_TRACKING)))
             for w in worlds for way, cm in conditions[1:]]
    seek_runs = [r for r in pushed if r.condition['nc'] == GOAL_SEEKING]
    seek_hits = sum(c.seek.hits for c in cells)
    track_hits = sum(c.track.hits for c in cells)
    worse = [c for c in cells if c.tracking_worse]
    claims = [
        Claim(quantity='goal seeking (HPF) shoved off its path near an obstacle',
              ours=(f'{arrivals(seek_runs)}/{len(seek_runs)} arrived, {seek_hits} '
                    'collisions'),
              paper='the field at the new position drives it away from the obstacle: it '
                    'recovers', figure='Fig. 17',
              agrees=arrivals(seek_runs) == len(seek_runs) and seek_hits == 0),
        Claim(quantity='path tracking (FM planned once) against goal seeking, same shoves',
              ours=(f'path tracking fares worse (more collisions, or as many and more '
                    f'clearance lost) in {len(worse)} of {len(cells)} world and shove cells, '
                    f'{track_hits} collisions in all; clearance lost, tracking / seeking: '
                    + '; '.join(c.text for c in cells)),
              paper='path tracking heads back to the old path and may hit the corner of '
                    'the obstacle', figure='Fig. 17',
              agrees=len(worse) == len(cells)),
    ]
    n_places = sum(len(p) for p in places.values())
    which = ', '.join(f'{100 * size:.0f} cm {WAYS[way]}' for way, size in shoves)
    summary = (f'shoved ({which} the obstacle) before its own closest passes ({n_places} '
               f'places in {len(pushed)} runs, '
               f'{sum(seen[r.out] for r in pushed)} shoves happened), goal '
               f'seeking arrived every time with {seek_hits} collisions; path tracking had '
               f'{track_hits} and fared worse in {len(worse)} of {len(cells)} cells')
    notes = ("Places: on each NC's own unshoved run of the same seed (lockstep: the shoved "
             'run drives the same way up to its first shove), the up to '
             f'{PLACES} closest passes by an obstacle (under {100 * NEAR:.0f} cm, '
             f'{SPACING:g} m of path apart); each shove {LEAD:g} m of path before its pass, '
             'sideways toward the obstacle (never closer to it than '
             f'{100 * GAP:.0f} cm) or away from it, when the UGV first comes within 10 cm '
             'of the place (a later place off the path it takes after a shove may never be '
             "reached). `baseline` is the paper's: its fast marching path planned once, "
             'before the UGV moves; `baseline-replan` plans again from where it is on every '
             'map (a goal seeker with a fast marching planner). Clearance lost: the mean '
             'least clearance of the unshoved runs minus that of the shoved. Shoves seen: '
             f'ground-truth jumps over {100 * JUMP:.0f} cm.')
    return Result(claims=claims, summary=summary,
                  tables=[Table('per world, shove and NC', table)],
                  figures=[_plot(ctx, runs, worlds, ncs, places, shoves[-1])], data=[data],
                  notes=notes)


EXPERIMENT = Experiment('recovery', 'Fig. 17',
                        'pushed off its path near an obstacle: goal seeking against path '
                        'tracking', run)
