"""``ispace run --edge-at-site``: perception at the site, the edge map and pose on the uplink.

The paper's Sec. VII edge-only transmission: the loop arrives as with frames on the uplink,
in lockstep, without and with delay.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from ispace_bringup.graph import expand
from ispace_bringup.system import RunConfig, run


def test_the_variant_relays_no_frame_and_every_nc_input_has_a_producer() -> None:
    placed = expand(['ugv0'], edge_at_site=True)
    made = {t for p in placed for t in p.topics('outputs', robots=['ugv0'], transport='raw')}
    relays = [p for p in placed if p.entry.cls.endswith(':DelayNode')]
    relayed = {t for p in relays for t in p.topics('inputs', robots=['ugv0'], transport='raw')}
    assert not any('camera' in t for t in relayed), relayed
    assert {'/ugv0/site/edge_map/compressed', '/ugv0/site/ugv_pose',
            '/ugv0/site/other_robots'} <= relayed
    nc = [p for p in placed if p.entry.name in ('edge_decoder', 'planner', 'control')]
    for p in nc:  # the NC reads nothing from the site's side but through a relay
        for t in p.topics('inputs', robots=['ugv0'], transport='raw'):
            assert '/site/' not in t and not t.startswith('/camera')
            assert t in made or t.endswith('goal_pose'), (p.entry.name, t)
    assert [p.entry.name for p in expand(['ugv0'])].count('edge_decoder') == 0


def test_ispace_run_edge_at_site_arrives_on_default(tmp_path: Path) -> None:
    out = tmp_path / 'edges'
    proc = subprocess.run(
        [str(Path(sys.executable).parent / 'ispace'), 'run', '--edge-at-site', '--json',
         '--out', str(out)], capture_output=True, text=True, timeout=240)
    assert proc.returncode == 0, proc.stderr[-2000:]
    s = json.loads(proc.stdout.strip().splitlines()[-1])
    assert s['reached'] and s['collisions'] == 0, s
    assert s['max_error_cm'] < 5.0 and s['frames_keep_up'] == 1.0, s


def test_edge_at_site_with_a_delay_arrives_on_default(tmp_path: Path) -> None:
    s = run(RunConfig(out=tmp_path / 'delay', edge_at_site=True, uplink_delay=0.15,
                      downlink_delay=0.15), log=lambda _: None)
    assert s['reached'] and s['collisions'] == 0, s
    assert s['max_error_cm'] < 5.0, s
    # the wall-clock accounting follows a frame through the encoded edge map's uplink
    assert s['frame_latency_ms']['n'] >= s['frames'] - 2, s['frame_latency_ms']
