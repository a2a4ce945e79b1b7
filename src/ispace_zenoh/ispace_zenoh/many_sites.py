"""One NC host serving many sites through one Zenoh router, all on this machine (no ROS).

Site ``k`` (``site<k>``, its UGV ``ugv<k>``) is a ROS domain of its own: the simulator of a
one-robot world, the camera and a site bridge (``mode: client``) to the router. The NC host
is one more domain: for every UGV its NC nodes (uplink relay, perception, control, planner,
downlink relay) in namespace ``ugv<k>`` and an NC bridge of its own, a client of the same
router. Only the router joins the domains; the key space (``ispace/site<k>/ugv<k>/...``)
keeps the sites apart, and so does access control: the run makes a CA and a certificate for
each site, the NC host and the router (:mod:`ispace_zenoh.certs`), every link is TLS, the
router forwards only each site's keys between it and the NC (``--serve``), and each bridge
takes only the router's and its far end's names.

Each site has its own clock, so on the NC host the topics that are one per site are taken
in the UGV's namespace: the NC bridge republishes the site's ``/clock`` as ``/ugv<k>/clock``
(every NC node of the UGV is remapped to it) and its camera stream as
``/ugv<k>/camera/image_raw/compressed`` (the uplink relay's input); the keys are the same
as the site's (:func:`ispace_zenoh.keys.key_topic` drops the UGV's namespace). Every process
paces to the wall clock; automatic discovery stays on this host and the domains are private.
"""

from __future__ import annotations

import os
import select
import signal
import socket
import subprocess
import time
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from ispace_bringup.config import RunConfig
from ispace_bringup.core import RunCore
from ispace_bringup.graph import expand
from ispace_bringup.placement import HOSTS, Grouping, Where, placement
from ispace_bringup.run_parameters import node_parameters
from ispace_common.processes import stop_processes
from ispace_common.scripts import script_path
from ispace_sim.world import world_path

from ispace_zenoh.certs import make_deployment, write_deployment
from ispace_zenoh.split import CLOCK, bridge_parameters, in_ugv_namespace
from ispace_zenoh.split_runner import bridge_command, nc_remaps

ROUTER_SCRIPT = 'ispace-zenoh-router'
ROUTER_WAIT = 10.0  # [s] for the router's ``ready`` line
NC_NAME = 'nc'  # the NC host's certificate name
ROUTER_NAME = 'router'  # the router's
_CLK_TCK = os.sysconf('SC_CLK_TCK')


@dataclass(frozen=True)
class Site:
    """Site ``index``: its name, its UGV and its ROS domain."""

    index: int
    domain: int

    @property
    def name(self) -> str:
        """The site's name (the keys' second part)."""
        return f'site{self.index}'

    @property
    def robot(self) -> str:
        """Its UGV's id (the NC's namespace)."""
        return f'ugv{self.index}'


@dataclass
class Proc:
    """A started process: what it runs (``kind``: a node name, ``bridge`` or ``router``)."""

    kind: str
    side: str  # 'site', 'nc' or 'router'
    robot: str
    popen: subprocess.Popen[bytes]


def domains(n: int, *, base: int | None = None) -> tuple[list[int], int]:
    """The sites' domains and the NC host's: ``n + 1`` consecutive private ids.

    :param base: the first; None: one of 101, 114, ..., 205 by this process's id.
    """
    first = 101 + (os.getpid() % 9) * 13 if base is None else base
    if n < 1 or first < 0 or first + n > 232:
        raise ValueError(f'{n} sites from domain {first} do not fit in ROS domains 0..232')
    return list(range(first, first + n)), first + n


def free_port() -> int:
    """A TCP port free on 127.0.0.1 now."""
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return int(s.getsockname()[1])


def site_world(base: str, robot: str, out: Path) -> Path:
    """A copy of world ``base`` whose one robot is ``robot`` (marker 0: it is alone there)."""
    data = yaml.safe_load(world_path(base).read_text())
    data['robots'] = [{**data['robots'][0], 'id': robot, 'marker_id': 0}]
    data['name'] = f'{data.get("name", "world")}_{robot}'
    file = out / f'world_{robot}.yaml'
    file.write_text(yaml.safe_dump(data, sort_keys=False))
    return file


def site_parameters(site: Site, world_file: Path, endpoint: str, rate: float,
                    certs: Path | None = None) -> dict[str, dict[str, Any]]:
    """Every node's parameters of one site and of its UGV's NC, by fully qualified name.

    ``/<ugv>/bridge_site`` and ``/<ugv>/bridge_nc`` are the two bridges (both clients of the
    router at ``endpoint``).

    :param certs: the ``ispace certs`` folder of the run (None: plain links on loopback).
    """
    config = RunConfig(world=str(world_file), processes=True, camera_rate=rate,
                       stamped_commands=True)
    params = node_parameters(config, world_file)
    rid = site.robot
    bridges = bridge_parameters(
        site.name, rid, endpoint=endpoint, nc_name=NC_NAME, stamped=config.commands_stamped,
        site_tls='' if certs is None else str(certs / site.name),
        nc_tls='' if certs is None else str(certs / NC_NAME),
        router='' if certs is None else ROUTER_NAME)
    for side in bridges.values():
        side.update(mode='client', listen='', connect=endpoint)
    moved = in_ugv_namespace(rid, bridges)  # one per site: in the UGV's namespace
    uplink = params[f'/{rid}/uplink']
    uplink['input_topic'] = moved.get(uplink['input_topic'], uplink['input_topic'])
    params[f'/{rid}/bridge_site'] = bridges['site']
    params[f'/{rid}/bridge_nc'] = bridges['nc']
    return params


@dataclass
class Fleet:
    """The router, every site's processes and the NC host's; started and stopped together.

    :param n: the sites (one UGV each).
    :param work: a folder for the worlds, parameter files and each process's log.
    """

    n: int
    work: Path
    rate: float = 5.0
    world: str = 'default'
    base_domain: int | None = None
    clock_period: float | None = None  # [s] of the sims' /clock; None: the run's
    grouping: Grouping = 'node'  # how each site's and each NC's nodes share processes
    router: Proc | None = None
    cores: list[RunCore] = field(default_factory=list)  # one per site (and its UGV's NC)
    sites: list[Site] = field(default_factory=list)
    nc_domain: int = 0
    endpoint: str = ''
    tls: bool = True  # TLS with access control (else plain links on loopback)

    def start(self) -> None:
        """The router (once it is ready), then each site and its UGV's NC processes.

        :raises RuntimeError: the router did not come up.
        """
        site_domains, self.nc_domain = domains(self.n, base=self.base_domain)
        self.sites = [Site(k, d) for k, d in enumerate(site_domains)]
        self.endpoint = f'{"tls" if self.tls else "tcp"}/127.0.0.1:{free_port()}'
        if self.tls:
            write_deployment(self.certs, make_deployment(
                [s.name for s in self.sites], [NC_NAME], router=ROUTER_NAME,
                hosts=['127.0.0.1']))
        self._router()
        for site in self.sites:
            self._site(site)

    @property
    def procs(self) -> list[Proc]:
        """Every process started: the router, then each site's and its NC's (bridges too)."""
        out = [self.router] if self.router is not None else []
        for site, core in zip(self.sites, self.cores, strict=False):
            for name, popen in core.link_procs.items():
                out.append(Proc('bridge', core.links[name][0].host, site.robot, popen))
            for name, popen in core.procs.items():
                nodes = core.groups[name]
                kind = nodes[0].entry.name if len(nodes) == 1 else name.split('.')[-1]
                out.append(Proc(kind, core.placement.where(nodes[0].fqn).host, site.robot,
                                popen))
        return out

    @property
    def certs(self) -> Path:
        """The run's ``ispace certs`` folder."""
        return self.work / 'certs'

    def _router(self) -> None:
        exe = str(script_path('ispace_zenoh', ROUTER_SCRIPT))
        cmd = [exe, '--listen', self.endpoint]
        if self.tls:
            routes = ','.join(f'{s.name}/{s.robot}' for s in self.sites)
            cmd += ['--tls-dir', str(self.certs / ROUTER_NAME), '--serve', f'{NC_NAME}={routes}']
        popen = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
        self.router = Proc('router', 'router', '', popen)
        assert popen.stdout is not None
        ready, _, _ = select.select([popen.stdout], [], [], ROUTER_WAIT)
        line = popen.stdout.readline().decode(errors='replace') if ready else ''
        if not line.startswith('ready'):
            raise RuntimeError(f'the Zenoh router did not start: {line.strip()!r}')

    def _site(self, site: Site) -> None:
        rid = site.robot
        folder = self.work / site.name
        folder.mkdir(parents=True, exist_ok=True)
        params = site_parameters(site, site_world(self.world, rid, folder), self.endpoint,
                                 self.rate, self.certs if self.tls else None)
        if self.clock_period is not None:
            params['/sim']['clock_period'] = self.clock_period
        bridges = {side: params.pop(f'/{rid}/bridge_{side}') for side in ('site', 'nc')}
        env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', PYTHONUNBUFFERED='1')

        def launcher(where: Where, cmd: list[str],
                     base: dict[str, str]) -> tuple[list[str], dict[str, str]]:
            domain = site.domain if where.host == 'site' else self.nc_domain
            return cmd, dict(base, ROS_DOMAIN_ID=str(domain))

        core = RunCore(placement(expand([rid]), mode='many sites', grouping=self.grouping),
                       params, tmp=folder, logs=folder, env=env, launcher=launcher,
                       remaps=nc_remaps({rid: f'/{rid}{CLOCK}'}))
        for side in HOSTS:
            name = f'{rid}.bridge_{side}'
            core.add_link(name, Where(side, name),
                          bridge_command(rid, bridges[side], folder / f'bridge_{side}.yaml'))
        self.cores.append(core)
        core.start_all()

    def exited(self) -> list[str]:
        """The processes that have exited (``side/robot/kind: status``); empty when all run."""
        return [f'{p.side}/{p.robot}/{p.kind}: {p.popen.returncode}' for p in self.procs
                if p.popen.poll() is not None]

    def stop(self) -> None:
        """SIGINT to every process (the router last), a bounded wait, SIGKILL if it lingers."""
        for core in self.cores:
            core.stop()
        if self.router is not None:
            stop_processes([self.router.popen], sig=signal.SIGINT, timeout=5.0)

    def __enter__(self) -> Fleet:
        try:
            self.start()
        except BaseException:
            self.stop()
            raise
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


def cpu_seconds(pid: int) -> float:
    """User plus system CPU time [s] of process ``pid`` so far (/proc/<pid>/stat); 0 if gone."""
    try:
        stat = Path(f'/proc/{pid}/stat').read_text()
    except OSError:
        return 0.0
    fields = stat[stat.rindex(')') + 2:].split()
    return (int(fields[11]) + int(fields[12])) / _CLK_TCK  # utime, stime (fields 14, 15)


def machine_busy() -> tuple[float, float]:
    """Busy and total CPU time [s] of the whole machine so far (/proc/stat, every core)."""
    values = [int(v) for v in Path('/proc/stat').read_text().split('\n')[0].split()[1:]]
    idle = values[3] + values[4]  # idle, iowait
    total = sum(values[:8])  # without guest times, which user already counts
    return (total - idle) / _CLK_TCK, total / _CLK_TCK


@dataclass
class CpuWindow:
    """CPU use over a window: per process and of the machine, from two readings."""

    start: dict[int, float]
    machine: tuple[float, float]
    wall: float

    @classmethod
    def begin(cls, pids: list[int]) -> CpuWindow:
        """Read every process's CPU time and the machine's now."""
        return cls({p: cpu_seconds(p) for p in pids}, machine_busy(), time.monotonic())

    def end(self) -> tuple[dict[int, float], float, float]:
        """Each process's cores used (CPU s per wall s), the machine's, and the window [s]."""
        wall = time.monotonic() - self.wall
        used = {p: (cpu_seconds(p) - t0) / wall for p, t0 in self.start.items()}
        busy, total = machine_busy()
        cores = (os.cpu_count() or 1) * (busy - self.machine[0]) / max(total - self.machine[1],
                                                                      1e-9)
        return used, cores, wall


def by_kind(procs: list[Proc], used: Mapping[int, float]) -> dict[str, float]:
    """Cores used by each ``side/kind`` (``nc/perception``, ``site/sim``, ``router``)."""
    out: dict[str, float] = {}
    for p in procs:
        key = p.kind if p.side == 'router' else f'{p.side}/{p.kind}'
        out[key] = round(out.get(key, 0.0) + used.get(p.popen.pid, 0.0), 3)
    return out


def quantiles_ms(ages: list[float]) -> dict[str, float | None]:
    """p50, p90, p99 and max [ms] of capture-to-command ages [s]; None when there are none."""
    if not ages:
        return {'p50': None, 'p90': None, 'p99': None, 'max': None}
    a = np.asarray(ages) * 1e3
    return {'p50': round(float(np.quantile(a, 0.5)), 1),
            'p90': round(float(np.quantile(a, 0.9)), 1),
            'p99': round(float(np.quantile(a, 0.99)), 1), 'max': round(float(a.max()), 1)}


def pids(procs: list[Proc]) -> Iterator[int]:
    """The pids of ``procs``."""
    return (p.popen.pid for p in procs)
