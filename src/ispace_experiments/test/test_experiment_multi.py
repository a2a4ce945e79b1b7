"""The multi experiment's measures, claims and plots, on synthetic run folders."""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from ispace_bringup.config import RunConfig
from ispace_experiments.base import Context
from ispace_experiments.common import Run
from ispace_experiments.multi import (
    FALLBACK_RADIUS,
    RADII,
    awareness,
    figure_27,
    figure_dm,
    nearest_only_radius,
    robot_paths,
    safe_claim,
)


def _write(path: Path, header: list[str], rows: np.ndarray) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open('w', newline='') as f:
        w = csv.writer(f)
        w.writerow(header)
        w.writerows(rows.tolist())


def _fake_run(folder: Path, paths: dict[str, np.ndarray], *, world: str = 'antipodal2',
              seed: int = 0, **summary: Any) -> Run:
    """A run folder as ``ispace run`` writes it for N robots: paths (N, 2) at 50 Hz."""
    n = len(next(iter(paths.values())))
    t = np.arange(n) * 0.02
    robots = {}
    for rid, xy in paths.items():
        cols = np.column_stack([t, xy, np.zeros(n)])
        _write(folder / rid / 'trajectory.csv', ['t', 'x', 'y', 'theta'], cols)
        robots[rid] = {'reached': True, 'start': [*xy[0], 0.0], 'goal': list(xy[-1])}
    xy = np.stack(list(paths.values()))
    d = np.linalg.norm(xy[:, None] - xy[None, :], axis=-1)
    d[np.arange(len(xy)), np.arange(len(xy))] = np.inf
    dm = d.min(axis=(0, 1))
    _write(folder / 'min_distance.csv', ['t', 'min_distance_m'], np.column_stack([t, dm]))
    base = {'robots': robots, 'all_arrived': True, 'makespan_s': float(t[-1]),
            'min_robot_distance_cm': float(100 * dm.min()), 'robot_collisions': 0,
            'obstacle_collisions': 0, 'stalls': 0}
    return Run({'figure': 'Fig. 27', 'world': world, 'awareness': 'all'}, seed,
               RunConfig(out=folder), {**base, **summary})


def _still(points: list[tuple[float, float]], n: int = 20) -> dict[str, np.ndarray]:
    return {f'ugv{k}': np.tile(p, (n, 1)).astype(float) for k, p in enumerate(points)}


def test_awareness_counts_the_others_within_the_radius() -> None:
    paths = _still([(0.0, 0.0), (1.0, 0.0), (3.0, 0.0)])
    a = awareness(paths, 1.5)
    # ugv0 and ugv1 see each other; ugv2 (2 m from ugv1) sees nobody
    assert a['mean_kept'] == pytest.approx(2 / 3)
    assert a['share_one'] == pytest.approx(2 / 3)
    assert a['share_at_most_one'] == 1.0
    assert a['share_nearest_kept'] == pytest.approx(2 / 3)
    assert awareness(paths, 2.5)['mean_kept'] == pytest.approx(4 / 3)
    assert math.isnan(awareness(_still([(0.0, 0.0)]), 1.0)['mean_kept'])


@pytest.mark.parametrize('seed', [0, 1, 2, 3])
def test_nearest_only_radius_keeps_each_partner_and_not_the_other_pairs(seed: int) -> None:
    rng = np.random.default_rng(seed)
    points: list[tuple[float, float]] = []
    for k in range(2):  # two pairs 3 m or more apart, each pair 0.3 to 0.9 m apart
        gap = rng.uniform(0.3, 0.9)
        x0 = 3.5 * k + rng.uniform(0, 0.5)
        points += [(x0, 0.0), (x0 + gap, rng.uniform(-0.1, 0.1))]
    paths = _still(points)
    widest = max(math.dist(points[0], points[1]), math.dist(points[2], points[3]))
    radius = nearest_only_radius([paths])
    assert widest <= radius < widest + 0.05 + 1e-9  # the smallest radius that keeps both
    assert awareness(paths, radius)['share_one'] == 1.0
    assert nearest_only_radius([_still([(0.0, 0.0)])]) == FALLBACK_RADIUS
    assert RADII[0] <= radius <= RADII[-1]


def test_robot_paths_put_every_robot_on_one_time_base(tmp_path: Path) -> None:
    n = 30
    a = np.column_stack([np.linspace(1, 3, n), np.full(n, 1.5)])
    run = _fake_run(tmp_path / 'r', {'ugv0': a, 'ugv1': a[::-1].copy()})
    t, paths = robot_paths(run)
    assert len(t) == n and set(paths) == {'ugv0', 'ugv1'}
    np.testing.assert_allclose(paths['ugv1'][0], [3.0, 1.5])


def test_safe_claim_needs_arrival_no_contact_and_room(tmp_path: Path) -> None:
    n = 25
    far = {'ugv0': np.column_stack([np.linspace(1.0, 1.5, n), np.full(n, 1.0)]),
           'ugv1': np.column_stack([np.linspace(3.0, 2.5, n), np.full(n, 2.0)])}
    good = _fake_run(tmp_path / 'a', far)
    kwargs = {'quantity': 'q', 'paper': 'p', 'figure': 'Fig. 27'}
    claim = safe_claim([good], **kwargs)
    assert claim.agrees and '1/1 runs all arrived' in claim.ours
    touching = _fake_run(tmp_path / 'b', far, robot_collisions=1)
    assert not safe_claim([good, touching], **kwargs).agrees
    close = _fake_run(tmp_path / 'c', far, min_robot_distance_cm=26.0)  # < 2 x 12 + 5 cm
    assert not safe_claim([close], **kwargs).agrees
    stalled = _fake_run(tmp_path / 'd', far, all_arrived=False, makespan_s=None)
    assert not safe_claim([stalled], **kwargs).agrees


def test_figures_are_written_from_run_folders(tmp_path: Path) -> None:
    rng = np.random.default_rng(7)
    runs = []
    for k, world in enumerate(('antipodal2', 'crossing', 'fig28')):
        n = 40
        starts = rng.uniform([0.5, 0.5], [3.5, 2.5], size=(2, 2))
        paths = {f'ugv{j}': np.linspace(s, s + rng.uniform(-0.3, 0.3, 2), n)
                 for j, s in enumerate(starts)}
        runs.append(_fake_run(tmp_path / f'run{k}', paths, world=world, seed=k))
    ctx = Context(name='multi', out=tmp_path / 'exp', seeds=(0,), quick=True, workers=1)
    ctx.out.mkdir()
    for name in (figure_27(ctx, runs), figure_dm(ctx, runs, title='t', filename='dm.png')):
        assert (ctx.out / name).stat().st_size > 1000
