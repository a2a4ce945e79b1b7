"""The GSM tuner's search and table, on a stand-in for the loop (the loop's runs cost minutes)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import pytest
import yaml
from ispace_bringup.config import RunConfig
from ispace_control.gsm import load_gain_table
from ispace_experiments.gsm_tune import ABS_A, TuneSpec, gain_row, run_cost, tune, write_table


def candidate_gains(config: RunConfig) -> list[float]:
    """The |A| row of the table a candidate run was given (through its parameter file)."""
    assert config.params_file is not None
    params = yaml.safe_load(Path(config.params_file).read_text())
    table = params['/**/control']['ros__parameters']['gsm_table']
    return list(load_gain_table(table, 'gsm').gain[0])


def fake_loop(best_b0: float, best_k: float):
    """A runner whose cost is least at (best_b0, best_k); it records what it ran."""
    ran: list[RunConfig] = []

    def runner(configs: Sequence[RunConfig]) -> list[dict[str, Any]]:
        ran.extend(configs)
        out = []
        for c in configs:
            row = candidate_gains(c)
            b0, k = row[0], (row[0] / row[1] - 1.0) / ABS_A[1]  # the family's parameters
            miss = abs(b0 - best_b0) + abs(k - best_k)
            out.append({'reached': True, 'total_time_s': 20.0, 'mean_error_cm': 0.5 + miss,
                        'max_error_cm': 2.0, 'collisions': 0})
        return out

    return runner, ran


SPEC = TuneSpec(delays=(0.0, 1.2), b0=(1.0, 0.7, 0.4), k=(0.1, 0.5), worlds=('default',),
                seeds=(1, 2))


def test_search_finds_the_gain_and_slope_and_runs_each_candidate_per_world_and_seed(
        tmp_path: Path) -> None:
    runner, ran = fake_loop(0.7, 0.5)
    rows, chosen = tune(SPEC, tmp_path, runner, log=lambda _s: None)
    assert [(c['b0'], c['k']) for c in chosen] == [(0.7, 0.5), (0.7, 0.5)]
    assert rows[0] == gain_row(0.7, 0.5) and rows[0][0] == 0.7 and rows[0][-1] < 0.05 + 1e-9
    # per delay: a climb over b0 at k = 0 (1.0, 0.7, 0.4 at the first delay; from 0.7 at
    # the second: 0.7, 0.4, 1.0), then over k (0.1, 0.5), each on 1 world x 2 seeds
    assert len(ran) == 2 * (3 + 2) * 2
    assert {c.nc for c in ran} == {'paper'} and {c.camera_noise for c in ran} == {4.0}
    slow = [c for c in ran if c.uplink_delay == 0.6]
    assert slow and all(c.downlink_delay == 0.6 and c.time_limit > 60.0 for c in slow)
    assert len({c.out for c in ran}) == len(ran)


def test_ties_go_to_the_larger_gain(tmp_path: Path) -> None:
    ran: list[RunConfig] = []

    def flat(configs: Sequence[RunConfig]) -> list[dict[str, Any]]:
        ran.extend(configs)
        return [{'reached': True, 'total_time_s': 20.0, 'mean_error_cm': 1.0,
                 'max_error_cm': 2.0, 'collisions': 0} for _ in configs]

    _, chosen = tune(SPEC, tmp_path, flat, log=lambda _s: None)
    assert all((c['b0'], c['k']) == (1.0, 0.0) for c in chosen)
    # the climb stops at the first step that does not pay: b0 1.0, 0.7 and k 0.1 per delay
    assert len(ran) == 2 * 3 * 2


def test_cost_counts_misses_collisions_and_time() -> None:
    ok = {'reached': True, 'total_time_s': 20.0, 'mean_error_cm': 1.0, 'max_error_cm': 4.0,
          'collisions': 0}
    assert run_cost(ok) == pytest.approx(0.01 + 0.25 * 0.04 + 0.002 * 20.0)
    missed = dict(ok, reached=False, total_time_s=None, sim_time_s=60.0)
    assert run_cost(missed) == pytest.approx(0.01 + 0.01 + 0.12 + 0.5)
    assert run_cost(dict(ok, collisions=2)) == pytest.approx(run_cost(ok) + 1.0)


def test_written_table_is_read_by_the_controller_with_its_abs_a_columns(tmp_path: Path) -> None:
    path = tmp_path / 'gsm.yaml'
    write_table(path, [gain_row(1.0, 0.0), gain_row(0.5, 0.1)], (0.0, 1.2), [], 'test')
    t = load_gain_table(path, 'gsm')
    assert list(t.abs_a) == list(ABS_A)
    assert t(0.0, 30.0) == 1.0
    assert t(1.2, 0.0) == pytest.approx(0.5) and t(1.2, 8.0) == pytest.approx(0.5 / 1.8, abs=1e-4)
    assert t(0.6, 0.0) == pytest.approx(0.75)
