"""The traffic schemes side by side: makespan over the longest single-robot run, D_M, contacts.

Each world is run with every ``--traffic`` scheme (``ispace_common.other_robots``), and each
of its robots alone in it (its obstacles kept: a world file of that robot only), so a scheme's
makespan is read against what the slowest robot needs without the others.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from ispace_sim.world import load_world, world_path

from ispace_experiments.base import Context
from ispace_experiments.common import TIME_LIMIT, Run, fmt

SCHEMES = ('rules', 'filter')  # the schemes compared (none: the paper's, in Fig. 27's runs)
MAKESPAN_TARGET = 1.5  # makespan over the longest single-robot run


def alone_world(world: str, robot_id: str, folder: Path) -> Path:
    """A world file of ``world`` with only ``robot_id`` (its obstacles kept), in ``folder``."""
    doc = yaml.safe_load(world_path(world).read_text())
    doc['robots'] = [r for r in doc['robots'] if r['id'] == robot_id]
    doc['name'] = f'{world}_{robot_id}'
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f'{world}_{robot_id}.yaml'
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


def scheme_runs(ctx: Context, worlds: Sequence[str], *, limit: float = TIME_LIMIT,
                schemes: Sequence[str] = SCHEMES, reuse: Sequence[Run] = (),
                alone: bool = True) -> tuple[list[Run], list[Run]]:
    """Every world with each scheme, and each of its robots alone, once per seed.

    :param reuse: runs already made (a world's with every NC aware of every robot, at this
        ``limit``), taken for their scheme instead of running it again.
    :param alone: run each robot alone too (without: no ratios; a cut run has none).
    :returns: (the fleets' runs, condition: world and traffic; the single-robot runs,
        condition: world and robot).
    """
    made = {(r.condition['world'], r.config.traffic, r.seed): r for r in reuse
            if r.config.sensing_radius == 0 and r.config.time_limit == limit}
    kept = [Run({'world': w, 'traffic': t}, seed, made[w, t, seed].config,
                made[w, t, seed].summary)
            for w in worlds for t in schemes for seed in ctx.seeds if (w, t, seed) in made]
    fleets = [({'world': w, 'traffic': t}, seed) for w in worlds for t in schemes
              for seed in ctx.seeds if (w, t, seed) not in made]
    singles = [({'world': w, 'robot': r.id}, seed) for w in (worlds if alone else ())
               for r in load_world(w).robots for seed in ctx.seeds]
    folder = ctx.out / 'worlds'
    configs = [ctx.config(f"{c['world']}_{c['traffic']}_s{seed}", seed=seed, world=c['world'],
                          traffic=c['traffic'], time_limit=limit) for c, seed in fleets]
    configs += [ctx.config(f"{c['world']}_{c['robot']}_alone_s{seed}", seed=seed,
                           world=str(alone_world(c['world'], c['robot'], folder)),
                           time_limit=limit) for c, seed in singles]
    summaries = ctx.runs(configs)
    runs = [Run(c, seed, cfg, s) for (c, seed), cfg, s
            in zip([*fleets, *singles], configs, summaries, strict=True)]
    order = {(w, t, seed): k for k, (w, t, seed) in enumerate(
        (w, t, seed) for w in worlds for t in schemes for seed in ctx.seeds)}
    fleet_runs = sorted([*kept, *runs[:len(fleets)]], key=lambda r: order[
        r.condition['world'], r.condition['traffic'], r.seed])
    return fleet_runs, runs[len(fleets):]


def _count(runs: Sequence[Run], key: str) -> int:
    return sum(int(r.summary.get(key) or 0) for r in runs)


def makespan_ratios(fleets: Sequence[Run], alone: Sequence[Run]) -> list[float]:
    """Each fleet run's makespan over its world's longest single-robot run of its seed.

    NaN where the fleet or a robot alone did not arrive.
    """
    out = []
    for r in fleets:
        longest = max((a.value('makespan_s') for a in alone
                       if a.condition['world'] == r.condition['world'] and a.seed == r.seed),
                      default=math.nan)
        out.append(r.value('makespan_s') / longest)
    return out


def scheme_rows(fleets: Sequence[Run], alone: Sequence[Run]) -> list[dict[str, Any]]:
    """One row per world and scheme: arrivals, makespan, its worst ratio, D_M, contacts."""
    rows = []
    for world in dict.fromkeys(r.condition['world'] for r in fleets):
        for traffic in dict.fromkeys(r.condition['traffic'] for r in fleets):
            mine = [r for r in fleets if r.condition == {'world': world, 'traffic': traffic}]
            ratios = makespan_ratios(mine, alone)
            worst = max(ratios) if ratios and all(map(math.isfinite, ratios)) else math.nan
            rows.append({
                'world': world, 'traffic': traffic,
                'all arrived': f"{sum(bool(r.summary.get('all_arrived')) for r in mine)}"
                               f'/{len(mine)}',
                'makespan [s]': fmt(float(np.nanmean([r.value('makespan_s') for r in mine])), 1)
                if any(math.isfinite(r.value('makespan_s')) for r in mine) else '-',
                'ratio, worst run': fmt(worst, 2),
                f'<= {MAKESPAN_TARGET:g}': 'yes' if worst <= MAKESPAN_TARGET else 'no',
                'D_M least [cm]': fmt(min((r.value('min_robot_distance_cm') for r in mine),
                                          default=math.nan), 1),
                'contacts r-r / r-o': f"{_count(mine, 'robot_collisions')} / "
                                      f"{_count(mine, 'obstacle_collisions')}",
                'stalls': _count(mine, 'stalls')})
    return rows
