r"""A 1280 x 960 calibrated camera at 10 Hz in the paced loop: whether perception keeps up.

The default world seen by the tilted, distorted camera of the calibration checks (20
degrees, k1 = -0.25, noise, blur, vignetting, flicker; its robot carrying an
``aruco_4x4_50`` tag), calibrated by ``ispace calibrate``, then ``ispace run --realtime``
(paced to the wall clock, every node in one process) at 10 Hz and no link delay (so
capture-to-command is the pipeline's own time), two ways:
the camera's JPEG on the uplink (the default) and perception at the site
(``--edge-at-site``: the uplink carries the edge map and the pose). Per run: arrival,
``frames_keep_up`` (the share of the camera's frames perception handled),
capture-to-command median and p90 [ms], the uplink's bytes a second (the relays'
``bytes_out`` over the run's time) and the max error against the ideal path.

    python bench/bench_calibrated_camera.py            # both modes, seeds 0-1
    python bench/bench_calibrated_camera.py --seeds 3 --rate 15
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

import yaml

CAMERA = {'width_px': 1280, 'height_px': 960, 'position': [2.0, 0.41, 3.0],
          'look_at': [2.0, 1.5], 'fov_deg': 75.0, 'distortion': [-0.25, 0.05, 0.0, 0.0, 0.0],
          'noise': 3.0, 'blur_px': 0.8, 'vignetting': 0.2, 'exposure_flicker': 0.05}
MODES = {'jpeg': {}, 'edges': {'edge_at_site': True}}


def measured_run(config: Any) -> tuple[dict[str, Any], int]:
    """One run; its summary and the first robot's uplink bytes (every uplink relay's)."""
    from ispace_bringup.system import run

    relays: list[Any] = []

    def hook(live: Any) -> None:
        if not relays:
            relays.extend(n for k, n in live.nodes.items() if k.startswith('uplink'))

    summary = run(config, log=lambda _: None, on_step=hook)
    return summary, sum(int(r.bytes_out) for r in relays)


def main() -> None:
    """Calibrate the camera once, run every mode and seed, print one table."""
    from ispace_bringup.system import RunConfig
    from ispace_sim.world import world_path

    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--seeds', type=int, default=2)
    ap.add_argument('--rate', type=float, default=10.0, help='camera frames per s')
    ap.add_argument('--delay', type=float, default=0.0, help='total loop delay [s]')
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix='bench_calibrated_') as tmp:
        doc = yaml.safe_load(world_path('default').read_text())
        doc['camera'] = dict(CAMERA, rate_hz=args.rate)
        doc['markers'] = 'aruco_4x4_50'
        world = Path(tmp) / 'tilted.yaml'
        world.write_text(yaml.safe_dump(doc))
        cal = Path(tmp) / 'cal.yaml'
        ispace = str(Path(sys.executable).parent / 'ispace')
        subprocess.run([ispace, 'calibrate', '--world', str(world), '--out', str(cal)],
                       check=True, capture_output=True)
        print('| mode | seed | reached | keep-up | capture->command median / p90 [ms] '
              '| uplink [KB/s] | max error [cm] |')
        print('|---|---|---|---|---|---|---|')
        for mode, extra in MODES.items():
            for seed in range(args.seeds):
                config = RunConfig(world=str(world), calibration=cal, realtime=True,
                                   uplink_delay=args.delay / 2, downlink_delay=args.delay / 2,
                                   seed=seed, out=Path(tmp) / f'{mode}{seed}', **extra)
                s, up = measured_run(config)
                c2c = s.get('capture_to_command_ms') or {}
                t = s['wall_time_s']  # paced: the run's sim time
                print(f"| {mode} | {seed} | {s['reached']} | {s.get('frames_keep_up')} | "
                      f"{c2c.get('p50')} / {c2c.get('p90')} | {up / 1e3 / t:.1f} | "
                      f"{s['max_error_cm']} |", flush=True)


if __name__ == '__main__':
    main()
