"""Pieces the loop experiments share: condition sweeps, per-condition figures, run files.

A *condition* is a mapping of what a group of runs shares (``nc``, ``world``, ``delay_s``,
``compensation``); :func:`sweep` runs every condition once per seed and keeps each run's
condition beside its summary, so the tables and plots group runs by condition.
``delay_s`` is the network delay of the loop [s], split evenly between the uplink and the
downlink (as ``ispace run --delay``), without jitter or loss.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from ispace_bringup.config import RunConfig
from numpy.typing import NDArray

from ispace_experiments.base import Context, mean_spread
from ispace_experiments.run_pool import Summary

Condition = Mapping[str, Any]
UNREACHABLE = 'barrier'  # the world of the unreachable experiment (Fig. 25)
# Each NC's line in the plots: what it is built from.
NC_LABELS = {'ispace': 'ispace (HPF, predictor)', 'paper': 'paper (HPF, GSM)',
             'baseline': 'baseline (FM, GSM)'}
# A loop run's time limit [s of sim time]: this plus TIME_PER_DELAY per second of loop
# delay, because GSM (the paper's and the baseline's compensation) trades speed for
# accuracy: the paper's NC takes ~20 s on `default` without delay and ~90 s at 1.2 s.
TIME_LIMIT = 60.0
TIME_PER_DELAY = 80.0  # [s of sim time per s of delay]
QUICK_TIME_LIMIT = 30.0  # [s] the quick versions' (the `empty` world takes 10 to 20 s)


def reachable_worlds() -> tuple[str, ...]:
    """The packaged worlds whose goal can be reached (all but the unreachable one)."""
    from ispace_sim.world import WORLD_NAMES

    return tuple(w for w in WORLD_NAMES if w != UNREACHABLE)


@dataclass(frozen=True)
class Run:
    """One run of a sweep: its condition, seed, configuration and summary."""

    condition: Condition
    seed: int
    config: RunConfig
    summary: Summary

    @property
    def out(self) -> Path:
        """The run's results folder."""
        return Path(self.config.out)

    def value(self, metric: str) -> float:
        """A figure of the summary as a float; NaN where it is missing (no arrival)."""
        v = self.summary.get(metric)
        return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else math.nan


def _label(condition: Condition, seed: int) -> str:
    """A run's folder name: the condition's values and the seed ('paper_d0.3_s0')."""
    parts = [f'd{v:g}' if k == 'delay_s' else str(v).replace('+', '-')
             for k, v in condition.items()]
    return '_'.join([*parts, f's{seed}'])


def run_options(condition: Condition, *, time_limit: float) -> dict[str, Any]:
    """The :class:`RunConfig` options of a condition (``delay_s``: half on each link).

    :param time_limit: the limit [s] without delay; TIME_PER_DELAY is added per s of delay.
    """
    options = dict(condition)
    delay = float(options.pop('delay_s', 0.0))
    return {**options, 'uplink_delay': delay / 2, 'downlink_delay': delay / 2,
            'time_limit': time_limit + TIME_PER_DELAY * delay}


def sweep(ctx: Context, conditions: Sequence[Condition], **common: Any) -> list[Run]:
    """Every condition once per seed of ``ctx``, in one batch of the run pool.

    The time limit is TIME_LIMIT (QUICK_TIME_LIMIT when quick) plus TIME_PER_DELAY per s of
    the condition's delay.

    :param common: :class:`RunConfig` options of every run (``world``, ...).
    """
    limit = QUICK_TIME_LIMIT if ctx.quick else TIME_LIMIT
    pairs = [(c, seed) for c in conditions for seed in ctx.seeds]
    configs = [ctx.config(_label(c, seed), seed=seed,
                          **{**common, **run_options(c, time_limit=limit)})
               for c, seed in pairs]
    summaries = ctx.runs(configs)
    return [Run(c, seed, config, s)
            for (c, seed), config, s in zip(pairs, configs, summaries, strict=True)]


def select(runs: Sequence[Run], **match: Any) -> list[Run]:
    """The runs whose condition has every value of ``match``."""
    return [r for r in runs if all(r.condition.get(k) == v for k, v in match.items())]


def values(runs: Sequence[Run], metric: str) -> list[float]:
    """``metric`` of each run (NaN where missing)."""
    return [r.value(metric) for r in runs]


def arrivals(runs: Iterable[Run]) -> int:
    """How many of the runs arrived."""
    return sum(bool(r.summary['reached']) for r in runs)


def mean_of(runs: Sequence[Run], metric: str) -> float:
    """The mean of ``metric`` over the runs that have it; NaN when none has."""
    v = [x for x in values(runs, metric) if math.isfinite(x)]
    return float(np.mean(v)) if v else math.nan


def std_of(runs: Sequence[Run], metric: str) -> float:
    """The spread (sample std) of ``metric`` over the runs that have it; 0 for one run."""
    v = [x for x in values(runs, metric) if math.isfinite(x)]
    return float(np.std(v, ddof=1)) if len(v) > 1 else 0.0


RUN_COLUMNS = ('reached', 'total_time_s', 'mean_error_cm', 'max_error_cm', 'collisions',
               'min_clearance_cm', 'mean_abs_curvature')


def run_rows(runs: Sequence[Run], **extra: Callable[[Run], Any]) -> list[dict[str, Any]]:
    """One CSV row per run: its condition, seed, the summary's figures and ``extra``'s."""
    return [{**r.condition, 'seed': r.seed, **{k: r.summary.get(k) for k in RUN_COLUMNS},
             **{k: f(r) for k, f in extra.items()}} for r in runs]


def groups(runs: Sequence[Run], keys: Sequence[str]) -> list[tuple[Condition, list[Run]]]:
    """The runs grouped by the values of ``keys`` of their condition, in first-seen order."""
    found: dict[tuple[Any, ...], list[Run]] = {}
    for r in runs:
        found.setdefault(tuple(r.condition.get(k) for k in keys), []).append(r)
    return [(dict(zip(keys, k, strict=True)), rs) for k, rs in found.items()]


def condition_table(runs: Sequence[Run], keys: Sequence[str]) -> list[dict[str, Any]]:
    """One report row per condition: arrivals, mean and spread of error and time."""
    rows = []
    for cond, rs in groups(runs, keys):
        rows.append({**cond, 'arrived': f'{arrivals(rs)}'
                     f'/{len(rs)}',
                     'mean error [cm]': mean_spread(values(rs, 'mean_error_cm')),
                     'max error [cm]': mean_spread(values(rs, 'max_error_cm')),
                     'total time [s]': mean_spread(values(rs, 'total_time_s'), digits=1),
                     'collisions': sum(int(r.summary.get('collisions') or 0) for r in rs)})
    return rows


def fmt(value: float, digits: int = 2) -> str:
    """A figure for a claim's text ('-' for NaN)."""
    return f'{value:.{digits}f}' if math.isfinite(value) else '-'


def read_csv_columns(path: Path) -> dict[str, NDArray[np.float64]]:
    """The numeric columns of a run's CSV file (trajectory.csv, ideal_path.csv) by name."""
    with path.open(newline='') as f:
        rows = list(csv.reader(f))
    if not rows:
        return {}
    table = np.array([[float(v) for v in row] for row in rows[1:]], dtype=float)
    table = table.reshape(-1, len(rows[0]))
    return {name: table[:, i] for i, name in enumerate(rows[0])}


def trajectory(run: Run) -> dict[str, NDArray[np.float64]]:
    """A run's trajectory.csv (t [s], x, y [m], theta, ..., error_m [m]), up to arrival.

    Samples after the UGV came within the goal tolerance are left off (the run's error
    is taken up to arrival too).
    """
    cols = read_csv_columns(run.out / 'trajectory.csv')
    if not cols or not run.summary.get('goal'):
        return cols
    gx, gy = run.summary['goal']
    near = np.flatnonzero(np.hypot(cols['x'] - gx, cols['y'] - gy) <= run.config.goal_tolerance)
    if len(near):
        cols = {k: v[:near[0] + 1] for k, v in cols.items()}
    return cols


def ideal_path(run: Run) -> NDArray[np.float64]:
    """A run's ideal path [m], shape (N, 2) (ideal_path.csv)."""
    cols = read_csv_columns(run.out / 'ideal_path.csv')
    if not cols:
        return np.zeros((0, 2))
    return np.stack([cols['x'], cols['y']], axis=1)


def plot_against_delay(ax: Any, runs: Sequence[Run], metric: str, *, line: str,
                       labels: Mapping[Any, str] | None = None, scale: float = 1.0) -> None:
    """Mean over seeds of ``metric`` against ``delay_s``, one line per ``line`` value.

    Error bars: the spread over seeds; a delay where no run has the figure is left out.

    :param labels: the legend text of each line value (default: the value).
    :param scale: multiplies the metric (units of the axis).
    """
    for (cond, rs) in groups(runs, [line]):
        points = [(d['delay_s'], mean_of(g, metric) * scale, std_of(g, metric) * scale)
                  for d, g in groups(rs, ['delay_s'])]
        points = [p for p in points if math.isfinite(p[1])]
        if not points:
            continue
        d, m, s = (np.array(v) for v in zip(*points, strict=True))
        name = cond[line]
        ax.errorbar(d, m, yerr=s, marker='o', ms=3, capsize=2,
                    label=(labels or {}).get(name, str(name)))
    ax.set_xlabel('network delay [s]')
    ax.set_ylim(bottom=0.0)
    ax.grid(alpha=0.3)


def draw_world(ax: Any, world_name: str) -> None:
    """The world's workspace and true obstacles on ``ax`` (map axes, metres, equal aspect)."""
    from ispace_sim.world import load_world
    from matplotlib.patches import Circle, Polygon, Rectangle

    world = load_world(world_name)
    ax.add_patch(Rectangle((0, 0), world.width, world.height, fill=False, lw=1.0, ec='k'))
    for ob in world.obstacles:
        colour = tuple(c / 255 for c in reversed(ob.color_bgr))
        if ob.kind == 'circle':
            ax.add_patch(Circle(ob.center, ob.radius, fc=colour, ec='k', lw=0.5, alpha=0.6))
        else:
            ax.add_patch(Polygon(ob.vertices, closed=True, fc=colour, ec='k', lw=0.5, alpha=0.6))
    ax.set_xlim(0, world.width)
    ax.set_ylim(0, world.height)
    ax.set_aspect('equal')
    ax.set_xlabel('x [m]')
    ax.set_ylabel('y [m]')


def planner_field(config: RunConfig, world_file: Path, *, start: Sequence[float],
                  goal: tuple[float, float]) -> Any:
    """The guidance field (``qcfpt.GuidanceField``) a run's planner solves at its start.

    From a noise-free frame of the world with the UGV at ``start`` (x, y, theta [m, rad]):
    the edges with the run's perception channels, its footprint cleared, grown as the run's
    planner grows them (the run's parameters: the NC's preset and the parameter file).
    """
    from ispace_bringup.graph import place
    from ispace_bringup.run_parameters import node_parameters
    from ispace_camera.render import RenderConfig, draw_scene, resolution_of
    from ispace_control.qcfpt import GuidanceField
    from ispace_evaluation.metrics import solve_edges
    from ispace_perception.edge_map import EdgeMapConfig, process_frame
    from ispace_perception.edges import EdgeConfig
    from ispace_sim.world import load_world

    world = load_world(world_file)
    robot = world.robots[0]
    params = node_parameters(config, world_file)

    def value(node: str, name: str) -> Any:
        return place(node, robot=robot.id).value(params, name)

    cfg = RenderConfig(width_px=value('camera', 'width_px'),
                       height_px=value('camera', 'height_px'))
    res = resolution_of(world, cfg)
    bgr = draw_scene(world, {robot.id: (start[0], start[1], start[2])}, config=cfg)
    edges = EdgeConfig(channels=value('perception', 'channels'))
    frame = process_frame(bgr, res, marker_id=robot.marker_id,
                          config=EdgeMapConfig(edges=edges))
    body = value('planner', 'body_radius')
    hf = solve_edges(frame.cells > 0, goal, resolution=res,
                     growth=body + value('planner', 'clearance_margin'),
                     start=(start[0], start[1]), footprint=body)
    return GuidanceField(hf.vx, hf.vy, res)


def run_tracker(config: RunConfig, world_file: Path) -> Any:
    """The tracker (``qcfpt.TrackerConfig``) of a run: its control node's parameters."""
    from dataclasses import fields

    from ispace_bringup.graph import place
    from ispace_bringup.run_parameters import node_parameters
    from ispace_control.qcfpt import TrackerConfig
    from ispace_sim.world import load_world

    robot = load_world(world_file).robots[0]
    control = place('control', robot=robot.id)
    params = node_parameters(config, world_file)
    return TrackerConfig(**{f.name: control.value(params, f.name)
                            for f in fields(TrackerConfig) if f.name != 'min_lookahead_steps'})


def replayed_lookahead(run: Run) -> NDArray[np.int64]:
    """The tracker's delta_L [cells] at each of a run's pose estimates, replayed offline.

    The run does not record delta_L, so its tracker (:func:`run_tracker`) is run again at
    every new pose estimate of ``trajectory.csv`` on :func:`planner_field` at the run's
    start. In a static world the field barely changes along a run, so this is the delta_L
    the run chose, up to each frame's edge noise.
    """
    from ispace_control.qcfpt import track

    world_file = run.out / 'world.yaml'
    start = run.summary['start']
    goal = (float(run.summary['goal'][0]), float(run.summary['goal'][1]))
    field = planner_field(run.config, world_file, start=start, goal=goal)
    tracker = run_tracker(run.config, world_file)
    tr = trajectory(run)
    if not tr:
        return np.zeros(0, np.int64)
    est = np.stack([tr['est_x'], tr['est_y'], tr['est_theta']], axis=1)
    new: NDArray[np.bool_] = np.asarray(np.isfinite(est).all(axis=1))
    new[1:] &= (np.diff(est, axis=0) != 0).any(axis=1)
    steps = [track((float(x), float(y), float(t)), field, cfg=tracker, goal=goal)
             for x, y, t in est[new]]
    return np.array([s.delta_l for s in steps if s.status == 'track'], np.int64)
