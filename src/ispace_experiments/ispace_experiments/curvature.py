"""Figs. 20, 21 (Case 3): the curvature along the path, HPF against fast marching.

Two views of path quality. The planned paths: the HPF path (``follow`` on the harmonic
field) and the FM path (``fast_marching.plan``), both on one map of each world (its true
obstacles on the camera's grid, grown as the planner grows them), so they differ only in
the planner. The driven paths: the true trajectories of the ``paper`` NC (HPF, goal
seeking) and the ``baseline`` NC (FM, path tracking). Every path is resampled at
:data:`SPACING` before its curvature is taken, so both are measured alike. The claim: FM's
curvature varies more (sudden turns), measured as the total variation of the curvature
per metre of path.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from ispace_camera.render import RenderConfig, resolution_of
from ispace_common.geometry import cell_to_map, map_to_cell, nearest_cell
from ispace_evaluation.metrics import discrete_curvature, obstacle_distance
from ispace_sim.world import World, load_world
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
    Run,
    fmt,
    ideal_path,
    reachable_worlds,
    run_rows,
    select,
    sweep,
    trajectory,
)

DRIVEN_WORLDS = ('default', 'cluttered')  # the runs' worlds
DELAY = 0.3  # [s] the paper's average network delay (Case 2)
QUICK_WORLDS = ('empty',)
# [m] every path is resampled at this arc length: the UGV's scale (its body is 0.24 m
# across), so a turn it has to drive counts and the grid's cell-size steps do not
SPACING = 0.10
# [m] a second, fine measure at two camera cells: it sees the paths' grid steps too
FINE_SPACING = 0.025
CLEARANCE_MARGIN = 0.01  # [m] the planner's default growth beyond the body radius
HPF, FM = 'paper', 'baseline'
NAMES = {HPF: 'HPF', FM: 'FM'}
KINDS = {'planned': 'planned paths (both planners on the true map)',
         'NC plan': "the NCs' own plans (each run's first)",
         'driven': 'driven paths (true trajectories)'}
Path2 = NDArray[np.float64]


def resample(path: Path2, spacing: float = SPACING) -> Path2:
    """The polyline (N, 2) [m] at equal arc-length steps of ``spacing`` [m]."""
    p = np.asarray(path, dtype=float).reshape(-1, 2)
    if len(p) < 2:
        return p
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])
    at = np.arange(0.0, s[-1], spacing)
    return np.stack([np.interp(at, s, p[:, 0]), np.interp(at, s, p[:, 1])], axis=1)


def curvature_profile(path: Path2, spacing: float = SPACING) -> tuple[Path2, Path2]:
    """Arc length [m] and signed curvature [1/m] along a path resampled at ``spacing``."""
    pts = resample(path, spacing)
    kappa = discrete_curvature(pts, min_step=0.0)
    return spacing * np.arange(1, len(kappa) + 1, dtype=float), kappa


def variation(path: Path2, spacing: float = SPACING) -> dict[str, float]:
    """The curvature figures of a path [m]: mean |k| [1/m], std, max |k|, variation per m.

    ``tv_per_m``: the total variation of the curvature, sum |k[i+1] - k[i]|, over the
    path's length [1/m^2]: how suddenly the turning changes; ``tv_fine_per_m``: the same
    at FINE_SPACING.
    """
    s, k = curvature_profile(path, spacing)
    _, fine = curvature_profile(path, FINE_SPACING)
    if len(k) < 2 or len(fine) < 2:
        return {'length_m': 0.0, 'mean_abs': math.nan, 'std': math.nan, 'max_abs': math.nan,
                'tv_per_m': math.nan, 'tv_fine_per_m': math.nan}
    length = float(s[-1] + spacing)
    return {'length_m': length, 'mean_abs': float(np.abs(k).mean()), 'std': float(k.std()),
            'max_abs': float(np.abs(k).max()),
            'tv_per_m': float(np.abs(np.diff(k)).sum() / length),
            'tv_fine_per_m': float(np.abs(np.diff(fine)).sum() / length)}


def planned_paths(world: World) -> tuple[Path2, Path2, NDArray[np.bool_]]:
    """The HPF and FM paths [m] of the world's first robot, and the map they share.

    The map: the camera's grid, a cell occupied where its centre lies in an obstacle or
    outside the floor, grown by the body radius plus the planner's margin, the start's
    footprint kept free (the planner's configuration space).
    """
    from ispace_planner.configuration_space import configuration_space
    from ispace_planner.fast_marching import plan
    from ispace_planner.harmonic import follow, solve

    cfg = RenderConfig()
    res = resolution_of(world, cfg)
    rows, cols = np.mgrid[0:cfg.height_px, 0:cfg.width_px]
    x, y = cell_to_map(rows.ravel(), cols.ravel(), res)
    occupied = (obstacle_distance(np.stack([x, y], axis=1), world) <= 0.0).reshape(rows.shape)
    robot = world.robots[0]
    if robot.goal is None:
        raise ValueError(f'world {world.name}: its robot has no goal')
    start = tuple(float(v) for v in map_to_cell(robot.start[0], robot.start[1], res))
    goal = nearest_cell(robot.goal[0], robot.goal[1], res)
    space = configuration_space(occupied, growth=(robot.body_radius + CLEARANCE_MARGIN) / res,
                                robot=(start[0], start[1]), footprint=robot.body_radius / res)
    space[goal] = False
    hpf_rc = follow(solve(space, goal), (start[0], start[1]))
    fm_rc = plan(space, goal, start=(start[0], start[1]))
    paths = []
    for rc in (hpf_rc, fm_rc):
        px, py = cell_to_map(rc[:, 0], rc[:, 1], res)
        paths.append(np.stack([px, py], axis=1))
    return paths[0], paths[1], space


def _driven(run: Run) -> Path2:
    tr = trajectory(run)
    return np.stack([tr['x'], tr['y']], axis=1) if tr else np.zeros((0, 2))


def _plot_paths(ctx: Context, planned: dict[str, Any], runs: list[Run],
                worlds: tuple[str, ...]) -> str:
    """Fig. 20: each world's map with the planned paths and the first seed's trajectories."""
    fig, axes = figure_axes(1, len(worlds), width=4.8, height=3.8)
    for ax, world in zip(np.ravel(np.asarray(axes, dtype=object)), worlds, strict=True):
        hpf, fm, space, geom = planned[world]
        res = geom.width / space.shape[1]  # [m] per cell: the camera's grid
        ax.imshow(space, origin='lower', cmap='Greys', alpha=0.35,
                  extent=(0, space.shape[1] * res, 0, space.shape[0] * res))
        ax.plot(hpf[:, 0], hpf[:, 1], 'C0-', lw=1.5, label='HPF planned (true map)')
        ax.plot(fm[:, 0], fm[:, 1], 'C3-', lw=1.5, label='FM planned (true map)')
        for nc, colour in ((HPF, 'C0'), (FM, 'C3')):
            shown = select(runs, world=world, nc=nc)
            if shown and len(p := ideal_path(shown[0])):
                ax.plot(p[:, 0], p[:, 1], f'{colour}:', lw=1.0,
                        label=f"{NAMES[nc]}: the NC's plan (--nc {nc})")
            if shown and len(p := _driven(shown[0])):
                ax.plot(p[:, 0], p[:, 1], f'{colour}--', lw=1.0,
                        label=f'{NAMES[nc]} driven (seed {shown[0].seed})')
        ax.set_aspect('equal')
        ax.set_title(world)
        ax.set_xlabel('x [m]')
        ax.set_ylabel('y [m]')
        ax.legend(fontsize=6, loc='lower right')
    fig.suptitle('HPF planner against fast marching (FM) planner')
    fig.tight_layout()
    return ctx.save_figure(fig, 'fig20_paths.png')


def _plot_curvature(ctx: Context, planned: dict[str, Any], runs: list[Run],
                    worlds: tuple[str, ...]) -> str:
    """Fig. 21: curvature against arc length, planned (top) and driven (bottom) paths."""
    fig, axes = figure_axes(2, len(worlds), width=4.8, height=2.8)
    axes = np.asarray(axes, dtype=object).reshape(2, len(worlds))
    for j, world in enumerate(worlds):
        hpf, fm = planned[world][:2]
        for path, name, colour in ((hpf, 'HPF', 'C0'), (fm, 'FM', 'C3')):
            s, k = curvature_profile(path)
            axes[0, j].plot(s, k, color=colour, lw=1.0, label=f'{name} planned')
        for nc, colour in ((HPF, 'C0'), (FM, 'C3')):
            shown = select(runs, world=world, nc=nc)
            if shown:
                s, k = curvature_profile(_driven(shown[0]))
                axes[1, j].plot(s, k, color=colour, lw=0.8,
                                label=f'{NAMES[nc]} driven (seed {shown[0].seed})')
        for i in range(2):
            if i == 1 and not select(runs, world=world):
                axes[i, j].axis('off')  # no runs on this world: its planned paths only
                continue
            axes[i, j].set_title(f'{world}: {"planned" if i == 0 else "driven"} path',
                                 fontsize=9)
            axes[i, j].set_xlabel('arc length [m]')
            axes[i, j].set_ylabel('curvature [1/m]')
            axes[i, j].grid(alpha=0.3)
            axes[i, j].legend(fontsize=7)
    fig.suptitle(f'Curvature along the path (resampled every {100 * SPACING:g} cm)')
    fig.tight_layout()
    return ctx.save_figure(fig, 'fig21_curvature.png')


def _claim(kind: str, rows: list[dict[str, Any]], worlds: tuple[str, ...]) -> Claim:
    """FM's curvature variation above HPF's on every world (driven: mean over seeds)."""
    def tv(world: str, name: str) -> float:
        v = [r['tv_per_m'] for r in rows if r['world'] == world and r['path'] == name
             and math.isfinite(r['tv_per_m'])]
        return float(np.mean(v)) if v else math.nan

    pairs = {w: (tv(w, 'HPF'), tv(w, 'FM')) for w in worlds}
    comparable = {w: p for w, p in pairs.items() if all(math.isfinite(v) for v in p)}
    ours = '; '.join(f'{w}: HPF {fmt(h, 1)}, FM {fmt(f, 1)}' for w, (h, f) in pairs.items())
    return Claim(f'{KINDS[kind]}: curvature variation [1/m^2] (total variation per metre)',
                 ours, 'FM varies more (sudden turns), HPF smoother', 'Figs. 20, 21',
                 all(f > h for h, f in comparable.values()) if comparable else None)


def _table(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One report row per kind, world and path: the curvature figures over its seeds."""
    out = []
    keys = dict.fromkeys((r['kind'], r['world'], r['path']) for r in rows)
    for kind, world, path in keys:
        mine = [r for r in rows if (r['kind'], r['world'], r['path']) == (kind, world, path)]
        out.append({'path': f'{kind} {path}', 'world': world, 'n': len(mine),
                    **{label: mean_spread((r[k] for r in mine), digits=digits)
                       for k, label, digits in (
                           ('length_m', 'length [m]', 2), ('mean_abs', 'mean abs [1/m]', 2),
                           ('std', 'std [1/m]', 2), ('max_abs', 'max abs [1/m]', 1),
                           ('tv_per_m', 'variation [1/m^2]', 1),
                           ('tv_fine_per_m', f'variation at {100 * FINE_SPACING:g} cm [1/m^2]',
                            1))}})
    return out


def run(ctx: Context) -> Result:
    """The planned paths of each world, the NCs' plans and driven paths of each run."""
    driven = QUICK_WORLDS if ctx.quick else DRIVEN_WORLDS
    # the planned paths of every world but the unreachable one (cheap: no runs)
    worlds = QUICK_WORLDS if ctx.quick else reachable_worlds()
    runs = sweep(ctx, [{'world': w, 'nc': nc} for w in driven for nc in (HPF, FM)],
                 uplink_delay=DELAY / 2, downlink_delay=DELAY / 2)
    planned: dict[str, Any] = {}
    rows: list[dict[str, Any]] = []
    for world in worlds:
        geom = load_world(world)
        hpf, fm, space = planned_paths(geom)
        planned[world] = (hpf, fm, space, geom)
        rows += [{'kind': 'planned', 'world': world, 'path': name, 'seed': '',
                  **variation(path)} for name, path in (('HPF', hpf), ('FM', fm))]
    for kind, path_of in (('NC plan', ideal_path), ('driven', _driven)):
        rows += [{'kind': kind, 'world': r.condition['world'],
                  'path': NAMES[r.condition['nc']], 'seed': r.seed, **variation(path_of(r))}
                 for r in runs]
    rows = [{k: round(v, 4) if isinstance(v, float) else v for k, v in r.items()}
            for r in rows]
    profiles = [{'kind': 'planned', 'world': w, 'path': name, 'seed': '', 's_m': round(s, 4),
                 'curvature_per_m': round(k, 4)}
                for w in worlds for name, p in zip(('HPF', 'FM'), planned[w][:2], strict=True)
                for s, k in zip(*curvature_profile(p), strict=True)]
    data = [ctx.write_csv('curvature.csv', rows), ctx.write_csv('curvature_runs.csv',
                                                                 run_rows(runs)),
            ctx.write_csv('curvature_profiles.csv', profiles)]
    kinds = {'planned': worlds, 'NC plan': driven, 'driven': driven}
    claims = [_claim(kind, [r for r in rows if r['kind'] == kind], ws)
              for kind, ws in kinds.items()]
    met = [k for k, c in zip(kinds, claims, strict=True) if c.agrees]
    missed = [k for k in kinds if k not in met]
    summary = (f"FM's curvature varies more than HPF's (at the UGV's {100 * SPACING:g} cm "
               f'scale) on every world for: {", ".join(met) or "none"}'
               + (f'; not for: {", ".join(missed)}' if missed else '')
               + f' (planned on {", ".join(worlds)}; runs on {", ".join(driven)})')
    return Result(claims=claims, summary=summary,
                  tables=[Table('curvature per path (runs: mean ± std over seeds)',
                                _table(rows))],
                  figures=[_plot_paths(ctx, planned, runs, worlds),
                           _plot_curvature(ctx, planned, runs, worlds)], data=data,
                  notes=f'Driven paths: network delay {DELAY:g} s (half on each link), up to '
                        'arrival. Planned paths: both planners on the same grown map of the '
                        'true obstacles. Curvature: Menger curvature of the path resampled '
                        f'every {100 * SPACING:g} cm (the claims and plots) and every '
                        f'{100 * FINE_SPACING:g} cm (the fine column). At the fine scale most '
                        "of the FM path's variation is its descent's grid steps (a diagonal "
                        'step every few cells, on the empty world too), not turns around '
                        'obstacles; at the coarse scale the turns remain.')


EXPERIMENT = Experiment('curvature', 'Figs. 20, 21', 'curvature along the path: HPF against '
                        'fast marching, planned and driven', run)
