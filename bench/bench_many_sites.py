"""One NC host, many sites, one Zenoh router: the capture-to-command curve against N (Sec. VII).

For N = 1, 2, 3, 4, 6, 8, ... (until the p99 passes the bound or a site gets no command):
N sites, each its own ROS domain with the simulator of a one-robot world, the camera at 5 Hz
and a site bridge, and the NC host's domain with N NCs (uplink, perception, control, planner,
downlink in ``ugv<k>``) and N NC bridges, all clients of one ``ispace-zenoh-router``, every
process paced to the wall clock (:mod:`ispace_zenoh.many_sites`). Over a window of wall time:
capture-to-command p50/p90/p99 (each command's stamp against its site's sim time at
arrival, 10 ms /clock resolution), frames commanded vs sent, and cores used by each kind
of process (/proc/<pid>/stat). Here the sites share the NC host's two cores: their cores
are shown apart, and ``others`` is what the rest of this machine used in the window.
``--json PATH`` writes every row (``n``, ``p50``, ``p99``, ``ok``, ``frames_keep_up``: frames
commanded per frame sent, ...); ``--groups robot`` runs each NC as one process.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import tempfile
import time
from pathlib import Path

from ispace_bringup.placement import GROUPINGS
from ispace_sim.world import load_world
from ispace_zenoh.many_sites import Fleet
from ispace_zenoh.many_sites_probe import measure

BOUND_MS = 200.0  # the p99 the NC host must keep
NC_KINDS = ('uplink', 'perception', 'control', 'planner', 'downlink', 'bridge')


def _row(r: dict) -> str:
    if not r['ok']:
        return f'| {r["n"]} | failed: {r["reason"]} (after {r["start_s"]} s) |'
    k = r['cores_by_kind']
    if 'nc/nc' in k:  # --groups robot: each NC's nodes are one process, its bridge another
        nc = f'group {k["nc/nc"]:.2f} / bridge {k.get("nc/bridge", 0.0):.2f}'
        site = f'group {k.get("site/site", 0.0):.2f} / bridge {k.get("site/bridge", 0.0):.2f}'
    else:
        nc = ' / '.join(f'{k.get("nc/" + name, 0.0):.2f}' for name in NC_KINDS)
        site = ' / '.join(f'{k.get("site/" + name, 0.0):.2f}' for name in ('sim', 'camera',
                                                                           'bridge'))
    return (f'| {r["n"]} | {r["p50"]} | {r["p90"]} | {r["p99"]} | {r["max"]} | '
            f'{r["frames_commanded"]}/{r["frames_sent"]} | {r["cores_nc_host"]:.2f} | '
            f'{nc} | {k.get("router", 0.0):.2f} | {r["cores_sites"]:.2f} ({site}) | '
            f'{r["cores_probes"]:.2f} | {r["cores_others"]:.2f} |')


def main() -> int:
    """Print the table, N by N, until the bound is passed; 0 unless it could not run."""
    p = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    p.add_argument('--counts', type=int, nargs='+', default=[1, 2, 3, 4, 6, 8, 10, 12])
    p.add_argument('--window', type=float, default=20.0, help='[s] of wall time measured')
    p.add_argument('--world', default='default')
    p.add_argument('--json', type=Path, help='also write every row here')
    p.add_argument('--clock-period', type=float,
                   help="[s] of the sims' /clock (default: the run's, 0.01)")
    p.add_argument('--groups', choices=GROUPINGS, default='node',
                   help="how each site's and each NC's nodes share processes (ispace run "
                        '--groups): node, one each; robot, one per NC and one per site')
    p.add_argument('--keep-going', action='store_true',
                   help='measure every count, also after the p99 passed the bound')
    args = p.parse_args()
    # SIGTERM as SIGINT: the fleet's processes are stopped on the way out
    signal.signal(signal.SIGTERM, signal.default_int_handler)
    goal = load_world(args.world).robots[0].goal
    assert goal is not None
    print('| N | p50 ms | p90 ms | p99 ms | max ms | frames commanded/sent | NC host cores | '
          'NC: uplink / perception / control / planner / downlink / bridge | router | '
          'sites (sim / camera / bridge) | probes | others |')
    print('|---|---|---|---|---|---|---|---|---|---|---|---|')
    rows = []
    for n in args.counts:
        t0 = time.monotonic()
        with tempfile.TemporaryDirectory(prefix='many_sites_') as tmp:
            with Fleet(n, Path(tmp), world=args.world, clock_period=args.clock_period,
                       grouping=args.groups) as fleet:
                r = measure(fleet, goal, window=args.window)
        r['run_s'] = round(time.monotonic() - t0, 1)
        r['groups'] = args.groups
        if r['ok']:  # frames the NCs answered per frame the sites sent
            r['frames_keep_up'] = round(r['frames_commanded'] / max(r['frames_sent'], 1), 3)
        rows.append(r)
        print(_row(r), flush=True)
        if args.json:
            args.json.write_text(json.dumps(rows, indent=1))
        if not args.keep_going and (not r['ok'] or r['p99'] is None or r['p99'] > BOUND_MS):
            break
    held = 0
    for r in rows:  # the largest N up to which every count kept the bound
        if not r['ok'] or r['p99'] is None or r['p99'] > BOUND_MS:
            break
        held = r['n']
    print(f'\nUGVs at 5 Hz held with p99 <= {BOUND_MS:.0f} ms: {held} '
          f'(counts tried: {[r["n"] for r in rows]})')
    return 0


if __name__ == '__main__':
    sys.exit(main())
