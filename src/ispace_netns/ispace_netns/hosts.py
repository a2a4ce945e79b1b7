"""Two hosts on one machine: a pair of Linux network namespaces joined by a veth pair.

Each namespace has its own loopback and one end of the veth (``veth0``, made inside the
namespaces: the host's own network never sees it) with an address on a private ``/30``
chosen off every route and address of the host. DDS discovery limited to ``LOCALHOST``
does not cross from one namespace to the other; only traffic sent to the far side's veth
address (a Zenoh link) does. Pure Python over the ``ip`` command (iproute2), no rclpy.
"""

from __future__ import annotations

import ipaddress
import itertools
import json
import os
import re
import shutil
import signal
import subprocess
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import Any

from ispace_common.processes import stop_processes

PREFIX = 'ispace'
# The pool the pair's /30 is taken from; a candidate on any host route or address is skipped.
POOL = ipaddress.IPv4Network('10.0.0.0/8')
DEVICE = 'veth0'  # the veth's name inside each namespace
IP_TIMEOUT = 10.0  # [s] bound on one `ip` command
STOP_TIMEOUT = 5.0  # [s] a process left running gets after SIGINT before SIGKILL

_counter = itertools.count()
_active: set[str] = set()  # the namespaces of this process's open pairs


class NetnsError(RuntimeError):
    """An ``ip`` command failed; the message carries its stderr."""


def _ip(*args: str, check: bool = True) -> subprocess.CompletedProcess[str]:
    """Run ``ip ARGS`` (bounded); raise :class:`NetnsError` on failure when ``check``."""
    done = subprocess.run(['ip', *args], capture_output=True, text=True, timeout=IP_TIMEOUT,
                          check=False)
    if check and done.returncode != 0:
        raise NetnsError(f"ip {' '.join(args)}: {done.stderr.strip() or done.returncode}")
    return done


def unavailable_reason() -> str | None:
    """Why network namespaces cannot be made here (for a pytest skip), or None if they can.

    Checks root, the ``ip`` command, and an actual ``ip netns add`` with a veth inside it
    (removed again), so a container without the capability or the veth driver is named.
    """
    if os.geteuid() != 0:
        return f'network namespaces need root (CAP_SYS_ADMIN); running as uid {os.geteuid()}'
    if shutil.which('ip') is None:
        return 'no `ip` command (apt package iproute2)'
    probe = f'{PREFIX}-{os.getpid()}-{next(_counter)}-probe'  # a leftover clean_leftovers takes
    try:
        _ip('netns', 'add', probe)
    except (NetnsError, OSError, subprocess.TimeoutExpired) as exc:
        return f'`ip netns add` failed: {exc}'
    try:
        _ip('-n', probe, 'link', 'add', 'name', 'probe0', 'type', 'veth', 'peer', 'name', 'probe1')
    except (NetnsError, OSError, subprocess.TimeoutExpired) as exc:
        return f'a veth pair cannot be made: {exc}'
    finally:
        _ip('-n', probe, 'link', 'del', 'probe0', check=False)
        _ip('netns', 'del', probe, check=False)
    return None


def ros_env(domain_id: int, base: Mapping[str, str] | None = None) -> dict[str, str]:
    """``base`` (default: this process's environment) on ROS domain ``domain_id``.

    Discovery is limited to ``LOCALHOST``: the namespace's own loopback, so a node hears only
    the nodes of its own namespace.
    """
    env = dict(os.environ if base is None else base)
    env.update(ROS_DOMAIN_ID=str(domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    return env


def namespaces() -> list[str]:
    """The names of the network namespaces that ``ip netns`` knows."""
    out = _ip('-j', 'netns', 'list').stdout.strip()
    return [str(n['name']) for n in json.loads(out)] if out else []


def _taken_networks() -> list[ipaddress.IPv4Network]:
    """Every IPv4 network of the host's routes (all tables) and addresses."""
    nets = []
    for route in json.loads(_ip('-j', '-4', 'route', 'show', 'table', 'all').stdout or '[]'):
        dst = route.get('dst', 'default')
        if dst != 'default':
            nets.append(ipaddress.IPv4Network(dst, strict=False))
    for link in json.loads(_ip('-j', '-4', 'addr').stdout or '[]'):
        for info in link.get('addr_info', []):
            nets.append(ipaddress.IPv4Network(f"{info['local']}/{info['prefixlen']}",
                                              strict=False))
    return nets


def free_network(seed: int, taken: Sequence[ipaddress.IPv4Network], *,
                 pool: ipaddress.IPv4Network = POOL) -> ipaddress.IPv4Network:
    """A /30 of ``pool`` that overlaps none of ``taken``, searched from one set by ``seed``.

    Different seeds (pid and counter) start at different places, so pairs made side by side
    get different networks (their namespaces keep them apart in any case).
    """
    base, count = int(pool.network_address), pool.num_addresses // 4
    index, tried = (seed * 2654435761) % count, 0
    while tried < count:
        net = ipaddress.IPv4Network((base + 4 * index, 30))
        hit = next((t for t in taken if net.overlaps(t)), None)
        if hit is None:
            return net
        # on to the first /30 past the taken network (wrapping at the pool's end)
        step = max(1, (int(hit.broadcast_address) + 1 - base) // 4 - index)
        index, tried = (index + step) % count, tried + step
    raise NetnsError(f'no /30 of {pool} is free of the host routes')


def _pid_alive(pid: int) -> bool:
    """Whether process ``pid`` runs (a zombie, killed but not reaped, does not)."""
    try:
        stat = Path(f'/proc/{pid}/stat').read_text()
    except FileNotFoundError:
        return False
    except OSError:
        return True
    return stat.rsplit(')', 1)[-1].split()[0] != 'Z'


def clean_leftovers(prefix: str = PREFIX) -> list[str]:
    """Remove the namespaces (and their veth) of ``prefix`` left by a process now dead.

    A namespace is named ``PREFIX-PID-N-ROLE``; it is a leftover if PID no longer runs, or
    is this process but the namespace is none of its open pairs. Others' live pairs stay.

    :returns: the names removed.
    """
    pattern = re.compile(rf'^{re.escape(prefix)}-(\d+)-\d+-[\w.]+$')
    removed = []
    for name in namespaces():
        match = pattern.match(name)
        if match is None or name in _active:
            continue
        pid = int(match.group(1))
        if pid == os.getpid() or not _pid_alive(pid):
            _ip('-n', name, 'link', 'del', DEVICE, check=False)
            _ip('netns', 'del', name, check=False)
            removed.append(name)
    return removed


@dataclass
class Host:
    """One side of a :class:`HostPair`: a network namespace and its veth address."""

    role: str
    name: str  # the namespace's name for `ip netns`
    address: str  # IPv4 address of its veth end
    device: str = DEVICE
    _procs: list[subprocess.Popen[bytes]] = field(default_factory=list, repr=False)

    def command(self, argv: Sequence[str]) -> list[str]:
        """``argv`` run inside this namespace (``ip netns exec NAME``: it execs ``argv``)."""
        return ['ip', 'netns', 'exec', self.name, *argv]

    def wrap(self, argv: Sequence[str],
             env: Mapping[str, str]) -> tuple[list[str], dict[str, str]]:
        """A process launcher's view: the command inside this namespace, the environment kept."""
        return self.command(argv), dict(env)

    def popen(self, argv: Sequence[str], *, env: Mapping[str, str] | None = None,
              **kwargs: Any) -> subprocess.Popen[bytes]:
        """Start ``argv`` inside this namespace; the pair stops it on exit if still running.

        :param env: its whole environment (default: this process's); :func:`ros_env` gives
            a ROS domain with ``LOCALHOST`` discovery.
        :param kwargs: passed to :class:`subprocess.Popen` (stdout, stderr, cwd, ...).
        """
        proc: subprocess.Popen[bytes] = subprocess.Popen(
            self.command(argv), env=dict(os.environ if env is None else env), **kwargs)
        self._procs.append(proc)
        return proc

    def run(self, argv: Sequence[str], *, timeout: float = IP_TIMEOUT,
            env: Mapping[str, str] | None = None) -> subprocess.CompletedProcess[str]:
        """Run ``argv`` inside this namespace to its end (bounded), output captured as text."""
        return subprocess.run(self.command(argv), capture_output=True, text=True,
                              timeout=timeout, check=False,
                              env=dict(os.environ if env is None else env))


class HostPair:
    """Two network namespaces joined by a veth pair on a private /30, as a context manager.

    On entry the leftovers of a killed run with the same prefix are removed, then the
    namespaces ``PREFIX-PID-N-ROLE`` are made with loopback up in each, the veth between them,
    and the addresses ``.1`` (first role) and ``.2`` (second) of the /30. On exit (also after
    an exception) the processes started through :meth:`Host.popen` that still run are
    stopped, then the veth and both namespaces are removed; :meth:`close` may be called more
    than once.
    """

    def __init__(self, prefix: str = PREFIX, roles: tuple[str, str] = ('site', 'nc')) -> None:
        if not re.fullmatch(r'[\w.]+', prefix + ''.join(roles)) or roles[0] == roles[1]:
            raise ValueError(f'bad prefix or roles: {prefix!r}, {roles!r}')
        self.prefix, self.roles = prefix, roles
        self.hosts: tuple[Host, Host] | None = None
        self.network: ipaddress.IPv4Network | None = None

    def __enter__(self) -> HostPair:
        clean_leftovers(self.prefix)
        n = next(_counter)
        names = [f'{self.prefix}-{os.getpid()}-{n}-{role}' for role in self.roles]
        self.network = free_network(os.getpid() * 1000 + n, _taken_networks())
        a, b = (str(self.network[1]), str(self.network[2]))
        self.hosts = (Host(self.roles[0], names[0], a), Host(self.roles[1], names[1], b))
        try:
            for host in self.hosts:
                _ip('netns', 'add', host.name)
                _active.add(host.name)
            _ip('link', 'add', 'name', DEVICE, 'netns', names[0], 'type', 'veth',
                'peer', 'name', DEVICE, 'netns', names[1])
            for host in self.hosts:
                _ip('-n', host.name, 'link', 'set', 'lo', 'up')
                _ip('-n', host.name, 'addr', 'add', f'{host.address}/30', 'dev', DEVICE)
                _ip('-n', host.name, 'link', 'set', DEVICE, 'up')
        except BaseException:
            self.close()
            raise
        return self

    def __exit__(self, kind: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    @property
    def a(self) -> Host:
        """The first role's host (``site`` by default)."""
        return self._hosts()[0]

    @property
    def b(self) -> Host:
        """The second role's host (``nc`` by default)."""
        return self._hosts()[1]

    def host(self, role: str) -> Host:
        """The host of ``role``."""
        return self._hosts()[self.roles.index(role)]

    def _hosts(self) -> tuple[Host, Host]:
        if self.hosts is None:
            raise NetnsError('the pair is not made: use it as a context manager')
        return self.hosts

    def close(self) -> None:
        """Stop the processes started in the pair, remove the veth and both namespaces."""
        if self.hosts is None:
            return
        procs = [p for h in self.hosts for p in h._procs]
        stop_processes(procs, sig=signal.SIGINT, timeout=STOP_TIMEOUT)
        for host in self.hosts:
            if host.name in _active:
                _ip('-n', host.name, 'link', 'del', DEVICE, check=False)
        for host in self.hosts:
            if host.name in _active:
                _ip('netns', 'del', host.name, check=False)
                _active.discard(host.name)
