"""The paper's NC (``--nc paper``) in the whole loop: it arrives, and its GSM gain acts.

The paper's NC: the LoG (on each colour channel), the exact eq. (7), eq. (11a) as printed
with the one-cell probe, GSM its only delay compensation, plain Twists applied on arrival.
Lockstep runs.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest
from ispace_bringup.system import RunConfig, run


def _run(tmp_path: Path, name: str, **kw: object) -> dict:
    config = RunConfig(out=tmp_path / name, nc='paper', camera_noise=4.0, start_jitter=0.02,
                       seed=1, **kw)
    return run(config, log=lambda s: None)


def _trajectory(folder: Path) -> np.ndarray:
    """(t, x, y) rows of a run's trajectory.csv."""
    with (folder / 'trajectory.csv').open() as f:
        return np.array([[float(r['t']), float(r['x']), float(r['y'])] for r in csv.DictReader(f)])


@pytest.mark.parametrize('world', ['default', 'cluttered'])
def test_paper_nc_arrives_without_collision_at_0_and_0_3_s(tmp_path: Path, world: str) -> None:
    for delay in (0.0, 0.3):
        s = _run(tmp_path, f'{world}{delay}', world=world, uplink_delay=delay / 2,
                 downlink_delay=delay / 2, time_limit=90.0)
        assert s['reached'] and s['collisions'] == 0, s
        assert s['nc'] == 'paper' and s['compensation'] == 'gsm'


def test_gsm_changes_the_paper_nc_trajectory_and_bounds_its_error(tmp_path: Path) -> None:
    """With and without the gain at 1.2 s, over the first 30 s of each run."""
    got: dict[tuple[float, str], dict] = {}
    for delay in (1.2,):
        for mode in ('gsm', 'none'):
            got[delay, mode] = _run(tmp_path, f'{mode}{delay}', world='default',
                                    uplink_delay=delay / 2, downlink_delay=delay / 2,
                                    compensation=mode, time_limit=30.0)
    for delay in (1.2,):
        gsm, none = got[delay, 'gsm'], got[delay, 'none']
        assert gsm['compensation'] == 'gsm' and none['compensation'] == 'none'
        a, b = _trajectory(tmp_path / f'gsm{delay}'), _trajectory(tmp_path / f'none{delay}')
        n = min(len(a), len(b))
        apart = np.hypot(a[:n, 1] - b[:n, 1], a[:n, 2] - b[:n, 2]).max()
        assert apart > 0.05, (delay, apart)  # [m]: the gain changes where the robot goes
        assert gsm['collisions'] == 0 and none['collisions'] == 0
        # without the gain the robot weaves in place (the probe rule's heading swing): it
        # gets less far and strays more (measured: 1.1 against 6.7 cm at 0.6 s, 1.7 against
        # 9.6 cm at 1.2 s, 2.0 against 1.4 m and 0.8 against 0.5 m driven)
        assert gsm['max_error_cm'] < 0.5 * none['max_error_cm'], (delay, gsm, none)
        assert gsm['moved_m'] > none['moved_m'], (delay, gsm, none)
