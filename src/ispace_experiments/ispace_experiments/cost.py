"""Eqs. (12), (13): what edge detection saves over template matching, and the look-up cost.

Eq. (12): k = C_TM / C_ED. Counted: the multiply-adds of every window our detectors slide
over a 320 x 240 frame (:mod:`ispace_perception.edge_quality`), beside the paper's 7.3.
Measured: single-threaded CPU time, interleaved, on frames of every packaged world as the
NC receives them (Case 5 noise, the uplink's JPEG), of (a) the per-frame pipelines as the
NCs run them, ``obstacle_discs.template_frame`` (the baseline: obstacle centres, the UGV's
pose, the disc map) against ``edge_map.process_frame`` with the paper's grey LoG (edges, the
UGV's pose, the edge map), and (b) the obstacle detectors alone, ``templates.
obstacle_centres`` against ``edges.detect_edges_bgr``. The claims test ratios only: both
sides are timed in turn in one process, so a busy machine slows both alike.

Eq. (13): lambda_p = N_p / delta_L: N_p the points of the baseline's first plan (its runs'
``plan_points``), delta_L the dynamic look-ahead of the paper's NC's runs (replayed:
:func:`~ispace_experiments.common.replayed_lookahead`); and the measured time of a
nearest-point search over the N_p points against the walk of delta_L steps on the field.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

import cv2
import numpy as np
from ispace_camera.render import RenderConfig, render_overhead, resolution_of
from ispace_common.image_codec import jpeg_roundtrip
from ispace_control.path_tracking import TrackPath, path_reference
from ispace_control.qcfpt import reference_point
from ispace_perception.edge_map import EdgeMapConfig, process_frame
from ispace_perception.edge_quality import (
    edge_detection_ops,
    template_matching_ops,
    window_ops,
)
from ispace_perception.edges import EdgeConfig, detect_edges_bgr, kernel_size
from ispace_perception.obstacle_discs import DiscMapConfig, template_frame
from ispace_perception.templates import TemplateConfig, obstacle_centres
from ispace_sim.world import WORLD_NAMES, load_world

from ispace_experiments.base import (
    CAMERA_NOISE,
    Claim,
    Context,
    Experiment,
    Result,
    Table,
    figure_axes,
)
from ispace_experiments.common import (
    Run,
    fmt,
    ideal_path,
    planner_field,
    replayed_lookahead,
)

PAPER_K = 7.3  # eq. (12)
JPEG_QUALITY = 65
REPS, QUICK_REPS = 15, 4  # timed calls of each function per world
LOOKUPS = 2000  # timed look-ups of each kind
GRAY = EdgeConfig(channels='gray')  # the paper's NC's edges


def _frames(worlds: tuple[str, ...]) -> dict[str, tuple[np.ndarray, float, int]]:
    """A camera frame of each world as the NC decodes it, its resolution and marker id."""
    out = {}
    for name in worlds:
        world = load_world(name)
        cfg = RenderConfig(noise_std=CAMERA_NOISE, seed=1)
        frame = render_overhead(world, {r.id: r.start for r in world.robots}, config=cfg)
        out[name] = (jpeg_roundtrip(frame, JPEG_QUALITY), resolution_of(world, cfg),
                     world.robots[0].marker_id)
    return out


def interleaved_cpu_times(fns: dict[str, Callable[[], Any]], reps: int) -> dict[str, list[float]]:
    """CPU seconds of each call, the functions taking turns ``reps`` times (after one warm-up).

    OpenCV runs on one thread meanwhile, so a time is work done, not parallelism had.
    """
    threads = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        for fn in fns.values():
            fn()
        times: dict[str, list[float]] = {name: [] for name in fns}
        for _ in range(reps):
            for name, fn in fns.items():
                t0 = time.process_time()
                fn()
                times[name].append(time.process_time() - t0)
        return times
    finally:
        cv2.setNumThreads(threads)


def _quartiles(v: list[float]) -> tuple[float, float, float]:
    q = np.percentile(np.asarray(v, float), [25, 50, 75])
    return float(q[0]), float(q[1]), float(q[2])


def _detectors(bgr: np.ndarray, res: float, marker: int) -> dict[str, Callable[[], Any]]:
    """The four functions timed on one frame."""
    return {
        'template_frame': lambda: template_frame(bgr, res, marker_id=marker,
                                                 config=DiscMapConfig()),
        'process_frame': lambda: process_frame(bgr, res, marker_id=marker,
                                               config=EdgeMapConfig(edges=GRAY)),
        'obstacle_centres': lambda: obstacle_centres(bgr, config=TemplateConfig()),
        'detect_edges': lambda: detect_edges_bgr(bgr, GRAY),
    }


def _eq12_timing(ctx: Context, worlds: tuple[str, ...]) -> tuple[list[dict[str, Any]],
                                                                 dict[str, list[float]]]:
    """Per world: the two comparisons' times and ratios (k per interleaved pair)."""
    rows: list[dict[str, Any]] = []
    ratios: dict[str, list[float]] = {'pipeline': [], 'detector': []}
    for name, (bgr, res, marker) in _frames(worlds).items():
        t = interleaved_cpu_times(_detectors(bgr, res, marker), QUICK_REPS if ctx.quick
                                  else REPS)
        pipe = [a / b for a, b in zip(t['template_frame'], t['process_frame'], strict=True)]
        det = [a / b for a, b in zip(t['obstacle_centres'], t['detect_edges'], strict=True)]
        ratios['pipeline'] += pipe
        ratios['detector'] += det
        rows.append({'world': name,
                     **{f'{k}_ms': round(1e3 * float(np.median(v)), 3) for k, v in t.items()},
                     'k_pipeline': round(float(np.median(pipe)), 2),
                     'k_detector': round(float(np.median(det)), 2)})
    return rows, ratios


def operation_counts(width: int = 320, height: int = 240) -> list[dict[str, Any]]:
    """Eq. (12)'s counts: the paper's kernels, and ours (2-D windows and as we filter)."""
    tm = TemplateConfig()
    size, pad = tm.size_px, tm.size_px // 2
    k = kernel_size(GRAY.sigma, GRAY.ksize)
    # ours: the obstacle disc on the padded object mask, matched three times (response and
    # the two centroid sums); the UGV's grey circle and the two window sums of its contrast
    # test; the rotated colour templates on a 24 x 24 patch around one candidate
    ours_tm = (template_matching_ops(width + 2 * pad, height + 2 * pad, size_px=size,
                                     templates=3)
               + template_matching_ops(width, height, size_px=size, templates=3)
               + tm.heading_steps * 3 * window_ops(size + 4, size + 4, size))
    paper_tm, paper_ed = template_matching_ops(width, height), edge_detection_ops(width, height)
    ours_2d = edge_detection_ops(width, height, ksize=k, kernels=3)  # LoG, d/dx, d/dy
    ours_sep = edge_detection_ops(width, height, ksize=k, kernels=4, separable=True)
    return [
        {'count': 'paper (20 x 20 template, one 7 x 7 kernel)', 'C_TM': paper_tm,
         'C_ED': paper_ed, 'k': round(paper_tm / paper_ed, 2)},
        {'count': 'ours, 2-D windows (3 kernels: LoG, two gradients)', 'C_TM': ours_tm,
         'C_ED': ours_2d, 'k': round(ours_tm / ours_2d, 2)},
        {'count': 'ours, as filtered (4 separable passes)', 'C_TM': ours_tm, 'C_ED': ours_sep,
         'k': round(ours_tm / ours_sep, 2)},
    ]


def _eq13_runs(ctx: Context) -> tuple[list[Run], list[Run]]:
    """The baseline's first plans (short runs) and the paper's NC's runs (for delta_L)."""
    seeds = ctx.seeds
    base = [ctx.config(f'baseline_s{s}', seed=s, nc='baseline', time_limit=4.0) for s in seeds]
    hpf = [ctx.config(f'paper_s{s}', seed=s, nc='paper', time_limit=60.0,
                      goal=(0.6, 1.4) if ctx.quick else None) for s in seeds]
    summaries = ctx.runs([*base, *hpf])
    runs = [Run({'nc': c.nc}, c.seed, c, s) for c, s in zip([*base, *hpf], summaries,
                                                              strict=True)]
    return runs[:len(base)], runs[len(base):]


def _lookup_times(hpf: Run, path: np.ndarray, steps: int) -> dict[str, float]:
    """CPU seconds of one reference look-up each way: on the stored path, on the field.

    ``path_reference``: the baseline tracker's (every stored point checked, numpy, then
    d0 = ``steps`` cells along the path); ``python_search``: the same N_p checks one at a
    time (the paper's count, operation for operation); ``walk``: the goal-seeking tracker's
    ``steps``-cell walk on the HPF field.
    """
    start = hpf.summary['start']
    goal = (float(hpf.summary['goal'][0]), float(hpf.summary['goal'][1]))
    field = planner_field(hpf.config, hpf.out / 'world.yaml', start=start, goal=goal)
    rng = np.random.default_rng(0)
    poses = path[rng.integers(0, len(path), LOOKUPS)] + rng.normal(0, 0.02, (LOOKUPS, 2))
    cells = [field.to_cell(float(x), float(y)) for x, y in poses]
    track = TrackPath.of(path)
    d0 = steps * field.resolution
    points = [(float(x), float(y)) for x, y in path]

    def stored() -> None:
        for x, y in poses:
            path_reference(track, float(x), float(y), d0)

    def python_search() -> None:
        for x, y in poses:
            min(range(len(points)),
                key=lambda i: (points[i][0] - x) ** 2 + (points[i][1] - y) ** 2)

    def walk() -> None:
        for r, c in cells:
            reference_point(field, r, c, steps=steps)

    t = interleaved_cpu_times({'path_reference': stored, 'python_search': python_search,
                               'walk': walk}, 3)
    return {k: float(np.median(v)) / LOOKUPS for k, v in t.items()}


def _eq13(ctx: Context) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """N_p per baseline run, delta_L per HPF run, lambda_p and the look-up times."""
    base, hpf = _eq13_runs(ctx)
    rows = []
    for r in base:
        n_p = r.summary.get('plan_points')
        rows.append({'run': r.out.name, 'nc': 'baseline', 'plan_points': n_p,
                     'delta_l_mean': None})
    deltas = []
    for r in hpf:
        steps = replayed_lookahead(r)
        deltas += list(steps)
        rows.append({'run': r.out.name, 'nc': 'paper', 'plan_points': None,
                     'delta_l_mean': round(float(steps.mean()), 2) if len(steps) else None})
    plans = [int(r.summary['plan_points']) for r in base
             if isinstance(r.summary.get('plan_points'), int)]
    n_p = float(np.mean(plans)) if plans else math.nan
    d_l = float(np.mean(deltas)) if deltas else math.nan
    out: dict[str, Any] = {'n_p': n_p, 'delta_l': d_l, 'lambda': n_p / d_l,
                           'plans': len(plans), 'runs': len(base)}
    with_plan = [r for r in base if isinstance(r.summary.get('plan_points'), int)]
    if with_plan and deltas:
        path = ideal_path(with_plan[0])
        t = _lookup_times(hpf[0], path, max(1, round(d_l)))
        out.update({f'{k}_us': 1e6 * v for k, v in t.items()},
                   measured=t['path_reference'] / t['walk'],
                   measured_ops=t['python_search'] / t['walk'])
    return rows, out


def _plot(ctx: Context, timing: list[dict[str, Any]], ratios: dict[str, list[float]]) -> str:
    """The measured k per world and comparison, beside the counted ones and the paper's."""
    fig, ax = figure_axes(width=6.5, height=3.6)
    x = np.arange(len(timing))
    ax.bar(x - 0.2, [r['k_pipeline'] for r in timing], 0.4, label='per-frame pipelines')
    ax.bar(x + 0.2, [r['k_detector'] for r in timing], 0.4, label='obstacle detectors alone')
    ax.axhline(PAPER_K, color='k', ls='--', lw=1, label=f'paper, eq. (12): {PAPER_K}')
    ax.axhline(1.0, color='grey', lw=0.8)
    ax.set_xticks(x, [r['world'] for r in timing])
    ax.set_ylabel('k = time(template matching) / time(edges)')
    ax.set_title(f'Measured k (median of interleaved pairs; all: pipelines '
                 f'{np.median(ratios["pipeline"]):.1f}, detectors '
                 f'{np.median(ratios["detector"]):.1f})', fontsize=9)
    ax.legend(fontsize=7)
    return ctx.save_figure(fig, 'eq12_k.png')


def run(ctx: Context) -> Result:
    """Eq. (12) counted and timed; eq. (13) from baseline and HPF runs."""
    worlds = ('default',) if ctx.quick else WORLD_NAMES
    timing, ratios = _eq12_timing(ctx, worlds)
    counts = operation_counts()
    lam_rows, lam = _eq13(ctx)
    data = [ctx.write_csv('eq12_timing.csv', timing), ctx.write_csv('eq12_counts.csv', counts),
            ctx.write_csv('eq13_runs.csv', lam_rows)]
    claims = []
    ours_2d = counts[1]['k']
    claims.append(Claim(quantity='eq. (12) k counted: multiply-adds of our windows',
                        ours=f'{ours_2d} (2-D windows), {counts[2]["k"]} (as filtered)',
                        paper=f'{PAPER_K} (its 20 x 20 template, one 7 x 7 kernel)',
                        figure='eq. (12)', agrees=ours_2d > 1))
    for key, what in (('pipeline', 'template_frame / process_frame (as the NCs run them)'),
                      ('detector', 'obstacle_centres / detect_edges_bgr (edge pass alone)')):
        lo, mid, hi = _quartiles(ratios[key])
        claims.append(Claim(quantity=f'eq. (12) k measured: {what}',
                            ours=f'{mid:.2f} (quartiles {lo:.2f}-{hi:.2f}, '
                                 f'{len(ratios[key])} pairs)',
                            paper=f'edge detection cheaper, k ~ {PAPER_K}',
                            figure='eq. (12)', agrees=lo > 1.0))
    have = math.isfinite(lam['lambda'])
    claims.append(Claim(quantity='eq. (13) lambda_p = N_p / delta_L (baseline N_p, HPF delta_L)',
                        ours=(f'N_p {fmt(lam["n_p"], 0)} / delta_L {fmt(lam["delta_l"], 1)} = '
                              f'{fmt(lam["lambda"], 1)} ({lam["plans"]}/{lam["runs"]} baseline '
                              'runs gave a plan)' if have else
                              f'no plan_points in {lam["runs"]} baseline runs'),
                        paper='N_p >= delta_L, so lambda_p >= 1', figure='eq. (13)',
                        agrees=lam['lambda'] >= 1 if have else None))
    if 'measured' in lam:
        paper = f'the look-up is lambda_p ({fmt(lam["lambda"], 1)}) times cheaper'
        claims.append(Claim(
            quantity='eq. (13) measured, as the NCs do it: path_reference / field walk',
            ours=(f'{lam["measured"]:.2f} ({lam["path_reference_us"]:.1f} us: numpy search '
                  f'of {fmt(lam["n_p"], 0)} points; {lam["walk_us"]:.1f} us: '
                  f'{max(1, round(lam["delta_l"]))}-step walk)'),
            paper=paper, figure='eq. (13)', agrees=lam['measured'] > 1.0))
        claims.append(Claim(
            quantity='eq. (13) measured, check for check: Python search / field walk',
            ours=(f'{lam["measured_ops"]:.2f} ({lam["python_search_us"]:.1f} us: one point '
                  f'at a time; {lam["walk_us"]:.1f} us walk)'),
            paper=paper, figure='eq. (13)', agrees=lam['measured_ops'] > 1.0))
    summary = (f'counted, our edges cost 1/{ours_2d:g} of our template matching (paper 1/'
               f'{PAPER_K}); measured, the pipelines\' k is {np.median(ratios["pipeline"]):.1f}'
               f' and the detectors\' {np.median(ratios["detector"]):.1f}; lambda_p = '
               f'{fmt(lam["lambda"], 1)}')
    notes = ('Timing: CPU time (time.process_time) with OpenCV on one thread, the functions '
             'called in turn on the same frame, median of the per-pair ratios. The counts '
             "take the paper's (W - k)(H - k) k^2 per window; our edge pass filters 4 "
             "separable 7-tap passes. Look-ups: the baseline tracker's "
             '`path_tracking.path_reference` (numpy over all N_p points) and the '
             "goal-seeking tracker's `qcfpt.reference_point` (a Python loop, a bilinear "
             'read per step) at poses near the plan; the Python search checks the points one '
             'at a time, as the walk takes its steps, so its ratio compares operation counts '
             'and the other compares the implementations.')
    return Result(claims=claims, summary=summary,
                  tables=[Table('eq. (12) operation counts at 320 x 240', counts),
                          Table('eq. (12) CPU time per frame [ms] and k per world', timing),
                          Table('eq. (13) runs', lam_rows)],
                  figures=[_plot(ctx, timing, ratios)], data=data, notes=notes)


EXPERIMENT = Experiment('cost', 'eqs. (12), (13)',
                        'edge detection against template matching; the look-up cost', run)
