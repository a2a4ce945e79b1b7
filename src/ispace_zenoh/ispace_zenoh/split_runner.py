"""``ispace run --split netns``: the site and the NC on two hosts of one machine, over Zenoh.

This process makes the two hosts (:class:`~ispace_netns.hosts.HostPair`: namespaces
``site`` and ``nc`` joined by a veth) and the deployment's certificates (a CA, the site's and
the NC's, the NC's naming its veth address), then runs the processes run *inside the site
namespace* (``python -m ispace_zenoh.split_runner JOB``): its watcher (monitor, goals,
results) sits on the site's ROS domain beside the simulator and the camera, as it reads the
ground truth. That run starts the NC's nodes (relays, perception, planner, control) inside
the NC namespace on a ROS domain of their own, and one ``zenoh_bridge`` on each side: the
site's connects to the NC's veth address over TLS with mutual authentication, the NC's
listens there; each is given only its own folder of the certificates and its access control
takes only the other's name. DDS discovery reaches only each namespace's loopback: only
Zenoh crosses.

What crosses is :func:`ispace_zenoh.split.crossing` (up: ``/clock``, so the NC follows the
simulator's time, the camera stream and the goal; down: ``cmd_vel``) plus, down, the
evaluation traffic the watcher needs of the NC (:data:`EVALUATION`: the edge map whose
first copy gives the ideal path, the pose, control's commands, the plan, ``goal_reachable``
and the diagnostics); a real deployment (``ispace site``) does not send it.

``ispace_bringup.system`` finds :func:`run_split` through the entry point group
``ispace.splits`` (``netns``), so that the run's package does not depend on this one.
"""

from __future__ import annotations

import os
import pickle
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from ispace_bringup.config import RunConfig, RunError
from ispace_bringup.entries import Placed, topic_name
from ispace_bringup.graph import entry
from ispace_bringup.placement import Where
from ispace_bringup.results import Log
from ispace_bringup.runners import Params
from ispace_common.input_guard import DIAGNOSTICS_TOPIC
from ispace_sim.world import World

from ispace_zenoh.session import robot_endpoint
from ispace_zenoh.split import CLOCK, in_ugv_namespace

SITE = 'site'  # the site's name (its keys' second part and its certificate's name)
NC = 'nc'  # the NC's certificate name
PORT = 7447  # where the NC listens on its veth address
# NC topics the watcher takes for the evaluation: (node, role) of the graph table. The first
# guidance field gives the ideal path (the baseline's first plan), the relayed frames and
# the pose the stage latencies.
EVALUATION = (('uplink', 'output'), ('perception', 'edge_map'), ('perception', 'ugv_pose'),
              ('planner', 'guidance_field'), ('planner', 'plan'),
              ('planner', 'goal_reachable'), ('control', 'cmd_vel'))
# The same with --edge-at-site: the relayed edge map, the decoded grid, the relayed pose.
EVALUATION_EDGE = (('uplink', 'output'), ('edge_decoder', 'edge_map'),
                   ('uplink_pose', 'output'), *EVALUATION[3:])
BRIDGE = 'ispace-bridge'
BRIDGE_NODE = 'zenoh_bridge'


def evaluation_topics(robot: str, transport: str = 'compressed', *, edge_at_site: bool = False,
                      diagnostics: bool = True) -> tuple[str, ...]:
    """The NC topics of ``robot`` that come down for the watcher only (not in a deployment).

    :param diagnostics: with the NC's ``/diagnostics`` (every UGV's nodes: one UGV's bridges
        carry it).
    """
    roles = EVALUATION_EDGE if edge_at_site else EVALUATION
    return (*(topic_name(entry(node, edge_at_site=edge_at_site).template(role), robot=robot,
                         transport=transport) for node, role in roles),
            *((DIAGNOSTICS_TOPIC,) if diagnostics else ()))


def split_bridges(robot: str, *, endpoint: str, site_tls: str, nc_tls: str, transport: str,
                  stamped: bool, evaluation: bool, site: str = SITE, nc_name: str = NC,
                  edge_at_site: bool = False,
                  diagnostics: bool = True) -> dict[str, dict[str, Any]]:
    """Both bridges' parameters of one UGV; with ``evaluation``, the watcher's topics too.

    :param site_tls: the site's folder of ``ispace certs`` ('' on the NC's host).
    :param nc_tls: the NC's folder ('' on the site's host).
    :param edge_at_site: perception at the site: its outputs cross instead of the frames.
    """
    from ispace_zenoh.split import bridge_parameters, typed

    sides = bridge_parameters(site, robot, endpoint=endpoint, transport=transport,
                              stamped=stamped, site_tls=site_tls, nc_tls=nc_tls,
                              nc_name=nc_name, edge_at_site=edge_at_site)
    if evaluation:
        extra = typed(evaluation_topics(robot, transport, edge_at_site=edge_at_site,
                                        diagnostics=diagnostics), robot,
                      transport=transport, stamped=stamped)
        sides['nc']['outgoing'] += ',' + extra
        sides['site']['incoming'] += ',' + extra
    return sides


def take_in_namespace(robot: str, sides: dict[str, dict[str, Any]], params: Params) -> str:
    """At the NC, take the site's root topics in ``robot``'s namespace; its /clock topic there.

    :func:`ispace_zenoh.split.in_ugv_namespace` on both bridges' parameters (``sides``), and
    the robot's uplink relay pointed at its moved input (``params`` changed in place), so
    that several UGVs' bridges at one NC host do not each bring every robot the site's
    clock and frames.
    """
    moved = in_ugv_namespace(robot, sides)
    uplink = params.get(f'/{robot}/uplink')
    if uplink is not None:
        uplink['input_topic'] = moved.get(uplink['input_topic'], uplink['input_topic'])
    return moved.get(CLOCK, CLOCK)


def nc_remaps(clocks: Mapping[str, str]) -> Callable[[Placed], dict[str, str]]:
    """Each node's remappings at the NC: its robot's bridged /clock; none at the site.

    :param clocks: each robot's /clock topic at the NC (read when a node starts); a site-wide
        node at the NC follows the first robot's.
    """

    def remaps(placed: Placed) -> dict[str, str]:
        if placed.entry.at_site:
            return {}
        return {CLOCK: clocks[placed.robot or next(iter(clocks))]}
    return remaps


def bridge_command(robot: str, values: dict[str, Any], params_file: Path) -> list[str]:
    """The command of one side's bridge for ``robot`` (its parameters written to a file)."""
    import yaml

    fqn = f'/{robot}/{BRIDGE_NODE}'
    params_file.write_text(yaml.safe_dump({fqn: {'ros__parameters': values}}))
    from ispace_common.scripts import script_path

    return [str(script_path('ispace_zenoh', BRIDGE)), '--ros-args', '-r',
            f'__node:={BRIDGE_NODE}', '-r', f'__ns:=/{robot}', '--params-file', str(params_file)]


def run_split(config: RunConfig, world: World, *, params: Params, out: Path,
              log: Log) -> dict[str, Any]:
    """The run with the site and the NC in two network namespaces; the summary.

    :raises RunError: namespaces cannot be made here.
    """
    from ispace_common.signals import stop_requested
    from ispace_netns.hosts import HostPair, unavailable_reason

    from ispace_zenoh.certs import make_set, write_deployment

    if config.split != 'netns':
        raise RunError(f'--split {config.split}: not a way this run knows')
    reason = unavailable_reason()
    if reason is not None:
        raise RunError(f'--split netns: {reason}')
    with tempfile.TemporaryDirectory(prefix='ispace-split-') as tmp, HostPair() as pair:
        certs = Path(tmp) / 'certs'
        write_deployment(certs, make_set(SITE, NC, [pair.host('nc').address]))
        job = Path(tmp) / 'job.pickle'
        result = Path(tmp) / 'summary.pickle'
        job.write_bytes(pickle.dumps({
            'config': config, 'world': world, 'params': params, 'out': out,
            'site': pair.host('site'), 'nc': pair.host('nc'), 'certs': str(certs),
            'result': str(result)}))
        inner = pair.host('site').popen(
            [sys.executable, '-m', 'ispace_zenoh.split_runner', str(job)],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
        stream = inner.stdout
        assert stream is not None

        def relay() -> None:  # the run's log lines, as they come
            for line in stream:
                log(line.decode(errors='replace').rstrip('\n'))

        reader = threading.Thread(target=relay, daemon=True)
        reader.start()
        forwarded = False
        while inner.poll() is None:  # a stop signal to this process goes on to the run
            if stop_requested() and not forwarded:
                inner.send_signal(signal.SIGINT)
                forwarded = True
            time.sleep(0.1)
        reader.join(timeout=5.0)
        code = inner.returncode
        if not result.exists():
            raise RunError(f'--split netns: the run inside the site namespace failed '
                           f'(status {code}); its output is above')
        summary: dict[str, Any] = pickle.loads(result.read_bytes())
        if isinstance(summary, Exception):
            raise summary
        return summary


def _inner(job_file: Path) -> int:
    """The run inside the site namespace (the job this module's outer part wrote)."""
    from ispace_bringup.process_runner import run_domain, run_processes
    from ispace_common.signals import stop_on_signals
    from ispace_netns.hosts import Host, ros_env

    job = pickle.loads(job_file.read_bytes())
    config: RunConfig = job['config']
    site, nc = job['site'], job['nc']
    assert isinstance(site, Host) and isinstance(nc, Host)
    robots = [r.id for r in job['world'].robots]
    domain = run_domain(config)
    nc_domain = (domain + 1) % 233  # apart in any case: another namespace
    params = {fqn: dict(values) for fqn, values in job['params'].items()}
    sides: dict[str, dict[str, dict[str, Any]]] = {}
    clocks: dict[str, str] = {}  # each UGV's bridged /clock at the NC
    for i, rid in enumerate(robots):  # a pair of bridges per UGV, the NC's on its own port
        sides[rid] = split_bridges(
            rid, endpoint=robot_endpoint(f'tls/{nc.address}:{PORT}', i),
            site_tls=str(Path(job['certs']) / SITE), nc_tls=str(Path(job['certs']) / NC),
            transport=config.transport, stamped=config.commands_stamped, evaluation=True,
            edge_at_site=config.edge_at_site, diagnostics=i == 0)
        clocks[rid] = take_in_namespace(rid, sides[rid], params)
    logs = Path(job['out']) / 'logs'
    logs.mkdir(parents=True, exist_ok=True)
    tmp = Path(job_file).parent

    def launcher(where: Where, cmd: list[str],
                 env: dict[str, str]) -> tuple[list[str], dict[str, str]]:
        if where.host == 'site':  # here, on the site's domain
            return cmd, env
        wrapped: tuple[list[str], dict[str, str]] = nc.wrap(cmd, ros_env(nc_domain, env))
        return wrapped

    links: dict[str, tuple[Where, list[str]]] = {}
    for rid in robots:
        for side in ('nc', 'site'):
            name = f'{rid}.{BRIDGE_NODE}_{side}'
            links[name] = (Where(side, name), bridge_command(
                rid, sides[rid][side], tmp / f'bridge_{rid}_{side}.yaml'))
    try:
        with stop_on_signals():
            summary: Any = run_processes(
                config, job['world'], params=params, out=Path(job['out']),
                log=lambda s: print(s, flush=True), launcher=launcher, remaps=nc_remaps(clocks),
                links=links, goal_listeners=1, mode='split',
                summary={'mode': 'split', 'split': {
                    'how': 'netns', 'site': {'namespace': site.name, 'address': site.address,
                                             'domain_id': domain},
                    'nc': {'namespace': nc.name, 'address': nc.address,
                           'domain_id': nc_domain},
                    'links': {rid: robot_endpoint(f'tls/{nc.address}:{PORT}', i)
                              for i, rid in enumerate(robots)}}})
    except Exception as exc:  # handed to the outer process, which raises it
        summary = exc
    Path(job['result']).write_bytes(pickle.dumps(summary))
    return 0


if __name__ == '__main__':
    os.environ.setdefault('PYTHONUNBUFFERED', '1')
    sys.exit(_inner(Path(sys.argv[1])))
