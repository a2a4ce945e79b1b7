"""`ispace run --nc baseline` (paper Sec. V): template matching, fast marching, path tracking.

Lockstep runs of the whole loop with the baseline NC: it arrives on `default` and
`cluttered` without delay and at 0.3 s, without a collision, and the run's ideal path is
its first plan (``plan_points`` of them).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from ispace_bringup.system import RunConfig, run


@pytest.mark.parametrize(('world', 'delay'), [('default', 0.0), ('default', 0.3),
                                              ('cluttered', 0.0), ('cluttered', 0.3)])
def test_baseline_nc_arrives_without_collision(tmp_path: Path, world: str, delay: float) -> None:
    config = RunConfig(world=world, nc='baseline', uplink_delay=delay / 2,
                       downlink_delay=delay / 2, out=tmp_path / 'run')
    summary = run(config, log=lambda s: None)
    assert summary['reached'] and summary['collisions'] == 0, summary
    assert summary['nc'] == 'baseline' and summary['compensation'] == 'gsm'
    # the ideal path is the first plan: N_p points from the start to the goal
    ideal = np.loadtxt(tmp_path / 'run' / 'ideal_path.csv', delimiter=',', skiprows=1)
    assert len(ideal) == summary['plan_points'] > 100
    assert np.hypot(*(ideal[-1] - summary['goal'])) < 0.02
    assert summary['planner_solves']['fm'] >= 1 and summary['max_error_cm'] < 10.0


def test_an_unknown_nc_is_refused_with_exit_2(tmp_path: Path) -> None:
    import subprocess
    import sys

    ispace = str(Path(sys.executable).parent / 'ispace')
    result = subprocess.run([ispace, 'run', '--nc', 'fancy', '--out', str(tmp_path / 'bad')],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2, result
    assert '--nc' in result.stderr and 'baseline' in result.stderr
    assert not (tmp_path / 'bad').exists()
