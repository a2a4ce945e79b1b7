"""Fig. 26 (Case 5): camera gain 0.5 to 1.5 and gamma 0.6 to 1.6; edges lost and gained.

Two parts. Offline, for every (gain, gamma) of a grid: frames of ``default`` and
``cluttered`` rendered with the lighting, the Case 5 noise and the uplink's JPEG, edges
found with each HPF NC's channels, scored against the true obstacle boundaries (rendered
from the world, independent of the lighting; :func:`ispace_perception.edge_quality.
edge_scores`), and the HPF planned on that edge map from the start (the planner's
configuration space, ``follow``): does the path reach the goal, how close does it pass the
true obstacles. Closed loop: the paper's NC on ``default`` at the lighting corners and
nominal (camera parameters ``gain``, ``gamma`` by a parameter file). The claim: the HPF
plans paths in all cases despite lost and extra edges.
"""

from __future__ import annotations

from itertools import product
from typing import Any

import cv2
import numpy as np
from ispace_camera.render import (
    RenderConfig,
    apply_camera_effects,
    boundary_pixels,
    draw_scene,
    obstacle_mask,
    resolution_of,
    robot_mask,
)
from ispace_common.image_codec import jpeg_roundtrip
from ispace_evaluation.metrics import clearance, ideal_path, solve_edges
from ispace_perception.edge_map import EdgeMapConfig, process_frame
from ispace_perception.edge_quality import edge_scores
from ispace_perception.edges import EdgeConfig
from ispace_sim.world import World, load_world

from ispace_experiments.base import (
    CAMERA_NOISE,
    Claim,
    Context,
    Experiment,
    Result,
    Table,
    figure_axes,
    mean_spread,
)
from ispace_experiments.common import Run, arrivals, condition_table, run_rows

GAINS = (0.5, 0.75, 1.0, 1.25, 1.5)
GAMMAS = (0.6, 0.8, 1.0, 1.2, 1.4, 1.6)
CORNERS = ((0.5, 0.6), (0.5, 1.6), (1.5, 0.6), (1.5, 1.6))
NOMINAL = (1.0, 1.0)
WORLDS = ('default', 'cluttered')
CHANNELS = {'paper': 'gray', 'ispace': 'max'}  # each HPF NC's edge channels
JPEG_QUALITY = 65  # the camera's default: what the NC decodes
FRAMES = 3  # noisy frames scored per condition (different noise)
# An edge farther than this [px] from every true boundary is false: the 7 x 7 kernel's
# half-width (JPEG's chroma blocks move a colour channel's edge by a pixel or two).
FALSE_PX = 3.0
MARGIN = 0.13  # [m] the planner's growth beyond the edges: body radius + clearance margin
BODY = 0.12  # [m]
TIME_LIMIT = 45.0  # [s]: the nominal run takes ~20 s, a stuck one ends here
QUICK_GOAL = (0.6, 1.4)  # [m] on default


def _frame(world: World, gain: float, gamma: float, seed: int) -> np.ndarray:
    """A camera frame with the lighting, the Case 5 noise and the uplink's JPEG."""
    robot = world.robots[0]
    cfg = RenderConfig(gain=gain, gamma=gamma, noise_std=CAMERA_NOISE, seed=seed)
    scene = draw_scene(world, {robot.id: robot.start}, config=cfg)
    return jpeg_roundtrip(apply_camera_effects(scene, cfg), JPEG_QUALITY)


def _truth(world: World) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The true obstacle boundaries, the robot's (not false edges) and its surroundings."""
    cfg = RenderConfig()
    robot = world.robots[0]
    robots = robot_mask(world, {robot.id: robot.start}, config=cfg)
    near = cv2.dilate(robots.astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
    return boundary_pixels(obstacle_mask(world, cfg)), boundary_pixels(robots), near


def score(world: World, gain: float, gamma: float, channels: str, *,
          frames: int) -> dict[str, Any]:
    """Edge recall, false edges and the HPF's planned path for one lighting condition."""
    truth, robot_edges, near_robot = _truth(world)
    res = resolution_of(world, RenderConfig())
    robot = world.robots[0]
    assert robot.goal is not None  # packaged worlds have goals
    config = EdgeMapConfig(edges=EdgeConfig(channels=channels))
    recalls, falses = [], []
    first = None
    for seed in range(frames):
        frame = process_frame(_frame(world, gain, gamma, seed), res,
                              marker_id=robot.marker_id, config=config)
        s = edge_scores(frame.edge_map, truth, ignore=near_robot, false_px=FALSE_PX,
                        other_boundaries=robot_edges)
        recalls.append(s.recall)
        falses.append(s.false_share)
        if first is None:
            first = frame
    assert first is not None
    start = (robot.start[0], robot.start[1])
    field = solve_edges(first.cells > 0, robot.goal, resolution=res, growth=MARGIN,
                        start=start, footprint=BODY)
    path = ideal_path(field, start, resolution=res)
    reached = bool(np.hypot(*(path[-1] - np.asarray(robot.goal))) <= res * 1.5)
    return {'recall': float(np.mean(recalls)), 'false_share': float(np.mean(falses)),
            'plan_reaches_goal': reached,
            'plan_clearance_cm': round(100 * float(clearance(path, world, radius=BODY).min()),
                                       2),
            '_edges': first.edge_map, '_path': path}


def _offline(ctx: Context) -> list[dict[str, Any]]:
    """Every world, HPF NC's channels and (gain, gamma): the edge and plan figures."""
    worlds = ('default',) if ctx.quick else WORLDS
    grid = [*CORNERS, NOMINAL] if ctx.quick else list(product(GAINS, GAMMAS))
    ncs = ('paper',) if ctx.quick else tuple(CHANNELS)
    out = []
    for world_name, nc in product(worlds, ncs):
        world = load_world(world_name)
        for gain, gamma in grid:
            out.append({'world': world_name, 'nc': nc, 'gain': gain, 'gamma': gamma,
                        **score(world, gain, gamma, CHANNELS[nc],
                                frames=1 if ctx.quick else FRAMES)})
    return out


def _closed_loop(ctx: Context) -> list[Run]:
    """The paper's NC at the lighting corners and nominal, once per seed."""
    grid = [CORNERS[1]] if ctx.quick else [*CORNERS, NOMINAL]
    keys = [({'gain': g, 'gamma': y}, seed) for g, y in grid for seed in ctx.seeds]
    configs = [ctx.config(f'g{c["gain"]:g}_y{c["gamma"]:g}_s{seed}', seed=seed,
                          world='default', nc='paper', time_limit=TIME_LIMIT,
                          goal=QUICK_GOAL if ctx.quick else None,
                          params_file=ctx.params_file(
                              f'lighting_g{c["gain"]:g}_y{c["gamma"]:g}',
                              {'/camera': {'gain': c['gain'], 'gamma': c['gamma']}}))
               for c, seed in keys]
    return [Run(c, seed, config, s) for (c, seed), config, s
            in zip(keys, configs, ctx.runs(configs), strict=True)]


def _plot_frames(ctx: Context, rows: list[dict[str, Any]]) -> str:
    """Fig. 26: frames at the lighting corners and nominal, edges and the planned path."""
    shown = [r for r in rows if r['world'] == 'default' and r['nc'] == 'paper'
             and (r['gain'], r['gamma']) in (*CORNERS, NOMINAL)]
    world = load_world('default')
    fig, axes = figure_axes(1, len(shown), width=3.4, height=2.9)
    for ax, r in zip(np.ravel(np.asarray(axes, dtype=object)), shown, strict=True):
        frame = _frame(world, r['gain'], r['gamma'], 0)
        ax.imshow(frame[:, :, ::-1], extent=(0, world.width, 0, world.height))
        v, u = np.nonzero(r['_edges'])
        res = world.width / frame.shape[1]
        ax.plot((u + 0.5) * res, world.height - (v + 0.5) * res, 'r.', ms=0.6)
        ax.plot(r['_path'][:, 0], r['_path'][:, 1], 'k-', lw=1.5)
        ax.set_title(f'gain {r["gain"]:g}, gamma {r["gamma"]:g}\nrecall '
                     f'{100 * r["recall"]:.0f} %, false {100 * r["false_share"]:.0f} %',
                     fontsize=8)
        ax.set_xticks([])
        ax.set_yticks([])
    fig.suptitle('Lighting: the edges (red, grey LoG) and the planned HPF path (black)')
    return ctx.save_figure(fig, 'fig26_lighting.png')


def _plot_maps(ctx: Context, rows: list[dict[str, Any]]) -> str:
    """Recall and false share over (gain, gamma), per world and NC channels."""
    panels = sorted({(r['world'], r['nc']) for r in rows})
    gains = sorted({r['gain'] for r in rows})
    gammas = sorted({r['gamma'] for r in rows})
    fig, axes = figure_axes(2, len(panels), width=3.4, height=2.8)
    axes = np.asarray(axes, dtype=object).reshape(2, len(panels))
    for j, (world, nc) in enumerate(panels):
        for i, (key, name) in enumerate((('recall', 'edge recall'),
                                         ('false_share', 'false edges'))):
            grid = np.full((len(gains), len(gammas)), np.nan)
            for r in rows:
                if (r['world'], r['nc']) == (world, nc):
                    grid[gains.index(r['gain']), gammas.index(r['gamma'])] = r[key]
            ax = axes[i, j]
            im = ax.imshow(grid, origin='lower', vmin=0, vmax=1, cmap='viridis', aspect='auto')
            ax.set_xticks(range(len(gammas)), [f'{g:g}' for g in gammas], fontsize=7)
            ax.set_yticks(range(len(gains)), [f'{g:g}' for g in gains], fontsize=7)
            ax.set_xlabel('gamma')
            ax.set_ylabel('gain')
            ax.set_title(f'{name}: {world}, {CHANNELS[nc]} ({nc})', fontsize=8)
            fig.colorbar(im, ax=ax, fraction=0.046)
    return ctx.save_figure(fig, 'lighting_edge_maps.png')


def _claims(rows: list[dict[str, Any]], runs: list[Run]) -> list[Claim]:
    """The plans reach the goal; they keep clear of lost obstacles; edges are lost; the loop."""
    planned = sum(r['plan_reaches_goal'] for r in rows)
    crossing = [r for r in rows if r['plan_clearance_cm'] <= 0]
    nominal = [r for r in rows if (r['gain'], r['gamma']) == NOMINAL]
    lost = min(r['recall'] for r in rows) < min(r['recall'] for r in nominal) - 0.01
    extra = max(r['false_share'] for r in rows) > max(r['false_share'] for r in nominal) + 0.01
    arrived = arrivals(runs)
    hits = sum(int(r.summary.get('collisions') or 0) for r in runs)
    where = ', '.join(f'{r["world"]} {CHANNELS[r["nc"]]} {r["gain"]:g}/{r["gamma"]:g}'
                      for r in crossing[:4]) + (' ...' if len(crossing) > 4 else '')
    return [
        Claim(quantity='HPF path planned from the start to the goal',
              ours=f'{planned}/{len(rows)} lighting conditions (worlds x channels x grid)',
              paper='the HPF planner generates paths in all cases', figure='Fig. 26',
              agrees=planned == len(rows)),
        Claim(quantity='the planned path keeps clear of the true obstacles',
              ours=(f'{len(rows) - len(crossing)}/{len(rows)} clear (least clearance '
                    f'{min(r["plan_clearance_cm"] for r in rows):.1f} cm)'
                    + (f'; through an obstacle whose edges were lost: {where} '
                       '(world, channels, gain/gamma)' if crossing else '')),
              paper='the potential stays high at a missing contour: paths keep away',
              figure='Fig. 26 (Sec. VI.E)', agrees=not crossing),
        Claim(quantity='edges lost and false edges as the lighting changes',
              ours=(f'recall {100 * min(r["recall"] for r in rows):.1f}-'
                    f'{100 * max(r["recall"] for r in rows):.1f} % (nominal '
                    f'{100 * min(r["recall"] for r in nominal):.1f} %), false share up to '
                    f'{100 * max(r["false_share"] for r in rows):.1f} % (nominal '
                    f'{100 * max(r["false_share"] for r in nominal):.1f} %)'),
              paper='edges are lost and extra edges appear', figure='Fig. 26',
              agrees=lost or extra),
        Claim(quantity='`paper` closed loop arrives at every lighting, no collision',
              ours=f'{arrived}/{len(runs)} arrived, {hits} collisions',
              paper='(planning shown on one image; closed loop not shown)', figure='Fig. 26',
              agrees=arrived == len(runs) and hits == 0)]


def run(ctx: Context) -> Result:
    """Edge scores and plans over the lighting grid, and the closed loop at its corners."""
    rows = _offline(ctx)
    runs = _closed_loop(ctx)
    public = [{k: v for k, v in r.items() if not k.startswith('_')} for r in rows]
    data = [ctx.write_csv('lighting_edges.csv', public),
            ctx.write_csv('lighting_runs.csv', run_rows(runs))]
    claims = _claims(rows, runs)
    per_condition = [{'world': w, 'nc (channels)': f'{nc} ({CHANNELS[nc]})',
                      'recall': mean_spread(r['recall'] for r in public
                                            if (r['world'], r['nc']) == (w, nc)),
                      'false share': mean_spread(r['false_share'] for r in public
                                                 if (r['world'], r['nc']) == (w, nc)),
                      'plans reaching the goal': sum(r['plan_reaches_goal'] for r in public
                                                     if (r['world'], r['nc']) == (w, nc))}
                     for w, nc in sorted({(r['world'], r['nc']) for r in public})]
    planned = sum(r['plan_reaches_goal'] for r in rows)
    crossing = sum(r['plan_clearance_cm'] <= 0 for r in rows)
    hits = sum(int(r.summary.get('collisions') or 0) for r in runs)
    arrived = arrivals(runs)
    summary = (f'the HPF plans a path to the goal in {planned}/{len(rows)} lighting conditions'
               + (', edges being lost and false ones appearing' if claims[2].agrees else '')
               + (f'; in {crossing} the path crosses an obstacle whose edges were lost'
                  if crossing else '; every path keeps clear of the obstacles')
               + f"; the paper's NC arrives in {arrived}/{len(runs)} closed-loop runs with "
               f'{hits} collisions')
    notes = (f'Edges: {"one frame" if ctx.quick else f"{FRAMES} frames"} per condition with '
             f'camera noise {CAMERA_NOISE:g} and JPEG {JPEG_QUALITY}, the UGV at its start; '
             'a true boundary pixel is recalled with an edge within 1.5 px, an edge is false '
             f'farther than {FALSE_PX:g} px from every true boundary (obstacles and the UGV; '
             "edges near the UGV are not scored). Plan: the HPF on the first frame's edge "
             f'map, grown by {100 * MARGIN:.0f} cm, followed from the start; clearance of the '
             f'{BODY:g} m body from the true obstacles. Closed loop: `--nc paper` on '
             f"`default`, its camera's `gain` and `gamma` set by a parameter file.")
    return Result(claims=claims, summary=summary,
                  tables=[Table('edges and plans per world and NC (over the lighting grid)',
                                per_condition),
                          Table('closed loop (`paper`, default)',
                                condition_table(runs, ['gain', 'gamma']))],
                  figures=[_plot_frames(ctx, rows), _plot_maps(ctx, public)], data=data,
                  notes=notes)


EXPERIMENT = Experiment('lighting', 'Fig. 26',
                        'camera gain and gamma: edge recall, plans and the closed loop', run)

