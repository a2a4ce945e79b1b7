"""Sec. VII: edge pixels are few, the planner's memory is small, an edge-only uplink is cheap.

The paper: the edge pixels are "on the average 5 %" of the image; the method's memory is
"negligible (order of Kilobytes)"; sending only the edge pixels would use less bandwidth
than whole frames. Measured on every packaged world, one frame each of the ideal 320 x 240
camera with the experiments' camera noise (``CAMERA_NOISE``) and the robots at their
starts: the share of edge pixels (``edge_map.frame_features``, the ``ispace`` NC's colour
LoG); the memory of the edge map (OccupancyGrid cells, one byte each; packed, one bit), of
the guidance field as the planner sends it (two float32 a cell) and of the solver's
working arrays (its ``HarmonicField``); and the bytes a frame costs on the uplink: raw
BGR, the camera's JPEG (``jpeg_quality``) and the edge map's lossless PNG of an edge-only
uplink (``ispace_common.edge_msg``, what ``--edge-at-site`` sends).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from ispace_bringup.graph import entry
from ispace_camera.render import RenderConfig, render_overhead, resolution_of
from ispace_common.conversions import array_to_occupancy_grid
from ispace_common.edge_msg import grid_to_compressed
from ispace_common.geometry import nearest_cell
from ispace_common.image_codec import encode_jpeg
from ispace_perception.edge_map import (
    EdgeMapConfig,
    frame_features,
    frame_result,
    occupancy_cells,
)
from ispace_planner.configuration_space import configuration_space
from ispace_planner.harmonic import solve
from ispace_sim.world import WORLD_NAMES, load_world

from ispace_experiments.base import CAMERA_NOISE, Claim, Context, Experiment, Result, Table

PAPER_SHARE = 0.05  # the paper's average edge pixel share (quoted in the claim only)
QUICK_WORLDS = ('default', 'cluttered')
KB = 1000.0  # [bytes]
GROWTH = 0.13  # [m] the planner's: body radius 0.12 + clearance margin 0.01


def _nbytes(*arrays: np.ndarray) -> int:
    return int(sum(a.nbytes for a in arrays))


def world_figures(name: str, seed: int) -> dict[str, Any]:
    """One frame of world ``name``: its edge share, the memory and the uplink bytes."""
    world = load_world(name)
    config = RenderConfig(noise_std=CAMERA_NOISE)
    res = resolution_of(world, config)
    frame = render_overhead(world, {r.id: r.start for r in world.robots}, config=config,
                            rng=np.random.default_rng(seed))
    features = frame_features(frame, res)
    robot = world.robots[0]
    own = frame_result(features.edges, features.robots, resolution=res,
                       marker_id=robot.marker_id, config=EdgeMapConfig())
    cells = occupancy_cells(own.edge_map)  # grid rows, bottom first
    grid = array_to_occupancy_grid(cells, res)
    space = configuration_space(cells > 0, growth=GROWTH / res,
                                robot=nearest_cell(robot.start[0], robot.start[1], res),
                                footprint=robot.body_radius / res)
    goal = robot.goal or (world.width / 2, world.height / 2)
    field = solve(space, nearest_cell(goal[0], goal[1], res))
    quality = int(entry('camera').default('jpeg_quality'))
    return {
        'world': name, 'pixels': int(cells.size),
        'edge_share_pct': round(100 * float(features.edges.mean()), 2),
        'edge_map_kb': round(cells.nbytes / KB, 1),
        'edge_map_1bit_kb': round(cells.size / 8 / KB, 1),
        'field_sent_kb': round(2 * 4 * cells.size / KB, 1),
        'solver_arrays_kb': round(_nbytes(*(v for v in vars(field).values()
                                            if isinstance(v, np.ndarray))) / KB, 1),
        'raw_frame_kb': round(frame.nbytes / KB, 1),
        'jpeg_kb': round(len(encode_jpeg(frame, quality)) / KB, 2),
        'edge_png_kb': round(len(grid_to_compressed(grid, 'png').data) / KB, 2),
    }


def run(ctx: Context) -> Result:
    """Every world's frame figures; the claims: few edge pixels, small memory, cheap uplink."""
    worlds = QUICK_WORLDS if ctx.quick else WORLD_NAMES
    rows = [world_figures(w, seed) for w in worlds for seed in ctx.seeds[:1]]
    data = ctx.write_csv('sec7.csv', rows)
    share = [r['edge_share_pct'] for r in rows]
    mean_share = float(np.mean(share))
    sent = max(r['edge_map_kb'] + r['field_sent_kb'] for r in rows)
    working = max(r['solver_arrays_kb'] for r in rows)
    ratio = [r['edge_png_kb'] / r['jpeg_kb'] for r in rows]
    claims = [
        Claim(quantity='edge pixels, share of the image',
              ours=f'{mean_share:.1f} % on average ({min(share):.1f} to {max(share):.1f} % '
                   f'over {len(rows)} worlds)',
              paper=f'on the average {100 * PAPER_SHARE:.0f} % (always less than all)',
              figure='Sec. VII',
              agrees=PAPER_SHARE / 2 <= mean_share / 100 <= 2 * PAPER_SHARE),
        Claim(quantity="the planner's memory",
              ours=(f"edge map and field as sent {sent:.0f} KB at most, the solver's arrays "
                    f'{working:.0f} KB (320 x 240)'),
              paper='negligible (order of kilobytes), computed in place', figure='Sec. VII',
              agrees=sent < KB and working < KB),
        Claim(quantity='an edge-only uplink against frames',
              ours=(f"the edge map's PNG {min(ratio):.2f} to {max(ratio):.2f} of the JPEG "
                    f'frame ({min(r["edge_png_kb"] for r in rows):.2f} to '
                    f'{max(r["edge_png_kb"] for r in rows):.2f} KB against '
                    f'{min(r["jpeg_kb"] for r in rows):.1f} to '
                    f'{max(r["jpeg_kb"] for r in rows):.1f} KB)'),
              paper='transmitting only the edge pixels uses less bandwidth than whole frames',
              figure='Sec. VII', agrees=max(ratio) < 1.0),
    ]
    summary = (f'edge pixels {mean_share:.1f} % of the image on average; the edge map and '
               f"field as sent {sent:.0f} KB at most, the solver's arrays {working:.0f} KB; "
               f'the edge-only uplink {min(ratio):.2f} to {max(ratio):.2f} of a JPEG frame')
    notes = ('One frame per world (seed 0), the robots at their starts. Agrees: the edge '
             "share within a factor of 2 of the paper's 5 %; memory under 1000 KB (the "
             'order of kilobytes); the edge PNG smaller than the JPEG on every world. The '
             "solver's arrays are what one solve keeps (phi's log, the directions, masks: "
             "float64 here, more than the paper's in-place sweep needs).")
    return Result(claims=claims, summary=summary, tables=[Table('per world', rows)],
                  data=[data], notes=notes)


EXPERIMENT = Experiment('sec7', 'Sec. VII',
                        'edge pixel share, memory, and the bytes of an edge-only uplink', run)
