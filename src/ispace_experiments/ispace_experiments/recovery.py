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
SHOVES = (0.08, 0.15)  # [m] the sizes of the shoves (the 5 to 20 cm)
QUICK_SHOVES = (0.12,)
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
                 count: int = PLACES) -> list[dict[str, Any]]:
    """Where and which way to shove a UGV off ``path``: before its closest passes.

    The path's points are ranked by their distance to the nearest obstacle (the walls
    left out: a corner to cut is an obstacle's); the closest pass under ``NEAR`` (with
    ``LEAD`` of path before it) is taken, then the next one at least ``SPACING`` of path
    from those taken, up to ``count``. Each shove is ``LEAD`` of path before its pass,
    toward the side the nearer obstacle lies on.

    :param size: the shove [m] (> 0; its sign is chosen here), less where it would bring
        the body within ``GAP`` of the obstacle (a place with less than ``MIN_SHOVE`` of
        room is left out).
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
        moved = min(size, room)
        if moved >= MIN_SHOVE:
            out.append({'at': [round(float(at[0]), 4), round(float(at[1]), 4)],
                        'left': round(moved if d_left < d_right else -moved, 4)})
    return out


def shoved_world(name: str, shoves: list[dict[str, Any]], folder: Path) -> Path:
    """A copy of packaged world ``name`` whose first robot gets ``shoves``; its file."""
    doc = yaml.safe_load(world_path(name).read_text())
    doc['robots'][0]['shoves'] = shoves
    folder.mkdir(parents=True, exist_ok=True)
    size = abs(shoves[0]['left']) if shoves else 0.0
    path = folder / f'{name}_shove{round(100 * size)}.yaml'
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
          places: dict[tuple[str, str, int, float], list[dict[str, Any]]],
          size: float) -> str:
    """Per world: each NC's first-seed run without (dotted) and with the shoves of ``size``."""
    fig, axes = figure_axes(1, len(worlds), width=5.2, height=4.2)
    seed = min(r.seed for r in runs)
    for ax, world in zip(np.ravel(axes), worlds, strict=True):
        draw_world(ax, world)
        for i, nc in enumerate(ncs):
            for cm, style in ((0, ':'), (round(100 * size), '-')):
                shown = [r for r in select(runs, world=world, nc=nc, shove_cm=cm)
                         if r.seed == seed]
                tr = trajectory(shown[0]) if shown else {}
                if not tr:
                    continue
                label = (f'{NC_LABELS.get(nc, nc)}, shoved: {shown[0].summary["reason"]}, '
                         f'{shown[0].summary.get("collisions", 0)} collisions' if cm else None)
                ax.plot(tr['x'], tr['y'], style, color=f'C{i}', lw=1.0, label=label)
            for p in places.get((world, nc, seed, size), []):
                ax.plot(*p['at'], 'x', color=f'C{i}', ms=7)
        ax.set_title(f'{world}: shoves up to {100 * size:.0f} cm (x), dotted: unshoved',
                     fontsize=9)
        ax.legend(fontsize=6, loc='upper left')
    fig.suptitle('Pushed off the path near an obstacle: goal seeking against path tracking')
    return ctx.save_figure(fig, 'fig17_recovery.png')


def _figures(rs: list[Run]) -> dict[str, Any]:
    return {'arrived': f'{arrivals(rs)}/{len(rs)}',
            'collisions': sum(int(r.summary.get('collisions') or 0) for r in rs),
            'min clearance [cm]': spread(r.value('min_clearance_cm') for r in rs),
            'total time [s]': spread((r.value('total_time_s') for r in rs), digits=1),
            'shoves seen': sum(shoves_seen(trajectory(r)) for r in rs)}


@dataclass(frozen=True)
class Outcome:
    """One NC's shoved runs: arrivals, collisions, and the least clearance they cost.

    :param lost: mean least clearance of its unshoved runs minus that of its shoved ones
        [cm] (negative: it kept farther from the obstacles when shoved).
    """

    runs: int
    arrived: int
    hits: int
    clearance: float  # [cm] mean least clearance of the shoved runs
    lost: float  # [cm]

    @property
    def text(self) -> str:
        """The outcome in the claim's words."""
        return (f'{self.arrived}/{self.runs} arrived, {self.hits} collisions, least clearance '
                f'{self.clearance:.1f} cm (mean; {self.lost:+.1f} cm lost to the shoves)')


def _outcome(runs: list[Run], nc: str) -> Outcome:
    mine = [r for r in runs if r.condition['nc'] == nc]
    pushed = [r for r in mine if r.condition['shove_cm'] > 0]
    plain = [r for r in mine if r.condition['shove_cm'] == 0]

    def clear(rs: list[Run]) -> float:
        return float(np.nanmean([r.value('min_clearance_cm') for r in rs]))

    return Outcome(runs=len(pushed), arrived=arrivals(pushed),
                   hits=sum(int(r.summary.get('collisions') or 0) for r in pushed),
                   clearance=clear(pushed), lost=clear(plain) - clear(pushed))


def run(ctx: Context) -> Result:
    """The NCs without and with shoves; the claim: goal seeking recovers clear, tracking less."""
    worlds = QUICK_WORLDS if ctx.quick else WORLDS
    ncs = QUICK_NCS if ctx.quick else NCS
    sizes = QUICK_SHOVES if ctx.quick else SHOVES
    plain = [({'world': w, 'nc': nc, 'shove_cm': 0}, seed,
              ctx.config(f'{w}_{nc}_plain_s{seed}', seed=seed, world=w, nc=nc,
                         time_limit=TIME_LIMIT))
             for w in worlds for nc in ncs for seed in ctx.seeds]
    runs = _runs(ctx, plain)
    places: dict[tuple[str, str, int, float], list[dict[str, Any]]] = {}
    shoved = []
    for r in list(runs):  # lockstep: a shoved run drives as its plain run up to a shove
        w, nc = r.condition['world'], r.condition['nc']
        tr = trajectory(r)
        driven = np.stack([tr['x'], tr['y']], axis=1) if tr else np.zeros((0, 2))
        for size in sizes:
            key = (w, nc, r.seed, size)
            places[key] = shove_places(driven, load_world(w), size=size)
            label = f'{w}_{nc}_shove{round(100 * size)}_s{r.seed}'
            file = shoved_world(w, places[key], ctx.out / 'worlds' / label)
            shoved.append(({'world': w, 'nc': nc, 'shove_cm': round(100 * size)}, r.seed,
                           ctx.config(label, seed=r.seed, world=str(file), nc=nc,
                                      time_limit=TIME_LIMIT)))
    runs += _runs(ctx, shoved)
    rows = run_rows(runs, shoves_seen=lambda r: shoves_seen(trajectory(r)))
    data = ctx.write_csv('recovery.csv', rows)
    table = [{'world': w, 'nc': nc, 'shove [cm]': c, **_figures(rs)}
             for w in worlds for c in (0, *(round(100 * s) for s in sizes)) for nc in ncs
             if (rs := select(runs, world=w, nc=nc, shove_cm=c))]
    pushed = [r for r in runs if r.condition['shove_cm'] > 0]
    seek, track = (_outcome(runs, nc) for nc in (GOAL_SEEKING, PATH_TRACKING))
    claims = [Claim(
        quantity='shoved toward an obstacle off its path: goal seeking (HPF) against path '
                 'tracking (FM planned once)',
        ours=f'goal seeking {seek.text}; path tracking {track.text}',
        paper='path tracking heads back to the old path and may hit the corner; goal '
              'seeking is pushed away from the obstacle',
        figure='Fig. 17',
        agrees=(seek.arrived == seek.runs and seek.hits == 0
                and (track.hits > seek.hits or track.lost > seek.lost)))]
    n_places = sum(len(p) for p in places.values())
    summary = (f'each NC shoved up to {", ".join(f"{100 * s:.0f}" for s in sizes)} cm toward '
               f'the obstacle before its own closest passes ({n_places} places in '
               f'{len(pushed)} runs, {sum(shoves_seen(trajectory(r)) for r in pushed)} '
               f'shoves happened): goal seeking {seek.hits} collisions, least clearance '
               f'{seek.lost:+.1f} cm lost to the shoves; path tracking {track.hits}, '
               f'{track.lost:+.1f} cm')
    notes = ("Places: on each NC's own unshoved run of the same seed (lockstep: the shoved "
             'run drives the same way up to its first shove), the up to '
             f'{PLACES} closest passes by an obstacle (under {100 * NEAR:.0f} cm, '
             f'{SPACING:g} m of path apart); each shove {LEAD:g} m of path before its pass, '
             'sideways toward the obstacle but never closer to it than '
             f'{100 * GAP:.0f} cm, when the UGV first comes within 10 cm of the place (a '
             'later place off the path it takes after a shove may never be reached). '
             "`baseline` is the paper's: its fast marching path planned once, before the "
             'UGV moves; `baseline-replan` plans again from where it is on every map (a goal '
             'seeker with a fast marching planner). Shoves seen: ground-truth jumps over '
             f'{100 * JUMP:.0f} cm.')
    return Result(claims=claims, summary=summary,
                  tables=[Table('per world, NC and shove', table)],
                  figures=[_plot(ctx, runs, worlds, ncs, places, max(sizes))], data=[data],
                  notes=notes)


EXPERIMENT = Experiment('recovery', 'Fig. 17',
                        'pushed off its path near an obstacle: goal seeking against path '
                        'tracking', run)
