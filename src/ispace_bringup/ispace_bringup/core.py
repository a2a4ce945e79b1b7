"""The run core: it starts, watches and stops the nodes of a placement.

A :class:`~ispace_bringup.placement.Placement` says where each node of a run goes. The core
builds the nodes placed in the run's own process on its Context (:meth:`RunCore.build_here`;
the runner spins them) and runs every other process: a node of its own process runs its
console script, a process group runs ``ispace-group`` (:mod:`ispace_bringup.group`) with its
nodes. It watches them (:meth:`RunCore.check`): a process that exits is a fault, and with
``respawn`` it is started again (never one holding the simulator, which is the robot). Every
way of starting the system (:data:`ispace_bringup.placement.MODES`) goes through it; what
differs between them is the placement, the environment and how a host's processes are
started (``launcher``: e.g. inside a network namespace on a ROS domain of its own).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
from collections import Counter
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any

import yaml
from ispace_common.lifecycle import ManagedNode
from ispace_common.processes import stop_processes
from ispace_common.scripts import script_path
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter

from ispace_bringup.entries import Placed
from ispace_bringup.placement import Placement, Where

Params = dict[str, dict[str, Any]]
Log = Callable[[str], None]
# How a host's process is started: (where, command, environment) -> the command and
# environment to run, e.g. inside a network namespace on a domain of its own (netns.Host.wrap).
Launcher = Callable[[Where, list[str], dict[str, str]], tuple[list[str], dict[str, str]]]
# A node's own remappings (old topic -> new), e.g. its robot's bridged /clock at an NC host.
Remaps = Callable[[Placed], Mapping[str, str]]
# Times a process is started again at most in one run.
RESPAWN_LIMIT = 5
GROUP_SCRIPT = ('ispace_bringup', 'ispace-group')
# The services no one can call in one process (its Context does not discover others):
# each is one more entity that every wait of the executor visits, 7 per node.
QUIET = {'start_type_description_service': False}


def build_node(placed: Placed, values: Mapping[str, Any], context: Context, *,
               services: bool = False, in_process: bool = True,
               cli_args: list[str] | None = None) -> Node:
    """One node of the graph, built in this process on ``context``.

    :param services: with its parameter (and lifecycle) services (a live loop's console sets
        parameters through them); without, a run's executor has fewer entities to visit.
    :param in_process: with the entry's parameters for a run in one process, and without
        type description services (a process group keeps both as a node's process would).
    :param cli_args: the node's own ROS arguments (its remappings).
    """
    e = placed.entry
    args = (e.name,) if e.takes_name else ()
    kwargs: dict[str, Any] = {'context': context, 'start_parameter_services': services}
    if e.managed:
        kwargs['lifecycle_services'] = services
    if placed.namespace:
        kwargs['namespace'] = placed.namespace
    if cli_args:
        kwargs['cli_args'] = cli_args
    extra = {**e.in_process, **QUIET} if in_process else {}
    node: Node = e.load()(*args, **kwargs, parameter_overrides=[
        Parameter(k, value=v) for k, v in {**values, **extra}.items()])
    return node


def bring_up(nodes: Iterable[Node]) -> None:
    """Configure and activate every managed node: a lifecycle manager's work, done here."""
    for node in nodes:
        if isinstance(node, ManagedNode):
            node.bring_up()


def remap_args(remaps: Mapping[str, str]) -> list[str]:
    """ROS arguments of remappings (``-r old:=new`` each)."""
    return [arg for old, new in remaps.items() for arg in ('-r', f'{old}:={new}')]


class RunCore:
    """The nodes of a placement: built here, or started, watched and stopped as processes.

    :param params: every node's parameters by fully qualified name.
    :param tmp: a folder for the parameter files.
    :param logs: each process's log (``<process>.log``) and ``pids.json`` (node -> pid).
    :param env: the processes' environment (before the launcher's).
    :param respawn: start an exited process again (never the simulator's), at most
        ``RESPAWN_LIMIT`` times each.
    :param launcher: how a process is started on its host (default: as it is).
    :param remaps: each node's own remappings (default: none).
    :param edge_at_site: the placement is of the ``--edge-at-site`` graph (a group needs it
        to know its nodes).
    """

    def __init__(self, placement: Placement, params: Params, *, tmp: Path, logs: Path,
                 env: Mapping[str, str], respawn: bool = False, log: Log = print,
                 launcher: Launcher | None = None, remaps: Remaps | None = None,
                 edge_at_site: bool = False) -> None:
        self.placement = placement
        self.params, self.tmp, self.logs, self.env = params, tmp, logs, dict(env)
        self.respawn, self.log, self.launcher = respawn, log, launcher
        self.remaps = remaps or (lambda placed: {})
        self.edge_at_site = edge_at_site
        self.groups = placement.processes()  # process name -> its nodes
        self.procs: dict[str, subprocess.Popen[bytes]] = {}  # process name -> current
        self.respawns: Counter[str] = Counter()  # by node, each node of a restarted group
        self.faults: list[dict[str, Any]] = []  # every exit seen while the run went on
        self.pids_file = logs / 'pids.json'
        self.links: dict[str, tuple[Where, list[str]]] = {}  # processes that are no node's
        self.link_procs: dict[str, subprocess.Popen[bytes]] = {}

    def add_link(self, name: str, where: Where, cmd: list[str]) -> None:
        """A process that joins the hosts (a bridge): started first, watched, stopped last.

        It is no node of the graph: its exit is a fault, never started again.
        """
        if name in self.groups or name in self.links:
            raise ValueError(f'{name} names a process of the run already')
        self.links[name] = (where, cmd)

    def build_here(self, context: Context, *, services: bool = False,
                   built: Callable[[Placed, Node], None] | None = None) -> dict[str, Node]:
        """Build the nodes placed in this process, in table order; by full name.

        :param built: called with each node as soon as it is built (before the next).
        """
        nodes: dict[str, Node] = {}
        for p in self.placement.here():  # import every class first: none between two builds
            p.entry.load()
        for p in self.placement.here():
            node = build_node(p, self.params[p.fqn], context, services=services)
            nodes[p.fqn] = node
            if built is not None:
                built(p, node)
        return nodes

    def command(self, name: str) -> list[str]:
        """The command of process ``name`` (its parameters written to a file in ``tmp``)."""
        nodes = self.groups[name]
        file = self.tmp / f'{name}.yaml'
        if not self._where(name).grouped:
            p = nodes[0]  # a node of its own process: its console script
            file.write_text(yaml.safe_dump({p.fqn: {'ros__parameters': self.params[p.fqn]}}))
            exe = script_path(p.entry.module.split('.')[0], p.entry.script)
            args = ['--ros-args', '-r', f'__node:={p.entry.name}', '--params-file', str(file)]
            if p.namespace:
                args += ['-r', f'__ns:=/{p.namespace}']
            return [str(exe), *args, *remap_args(self.remaps(p))]
        file.write_text(yaml.safe_dump({
            'edge_at_site': self.edge_at_site,
            'nodes': [{'name': p.entry.name, 'robot': p.robot, 'remaps': dict(self.remaps(p)),
                       'parameters': self.params[p.fqn]} for p in nodes]}))
        return [str(script_path(*GROUP_SCRIPT)), '--spec', str(file)]

    def start(self, name: str) -> None:
        """Start (or start again) process ``name``."""
        cmd, env = self.command(name), dict(self.env)
        if self.launcher is not None:
            cmd, env = self.launcher(self._where(name), cmd, env)
        # A process started again appends to its log: the life that ended stays readable.
        with open(self.logs / f'{name}.log', 'a' if name in self.procs else 'w') as fh:
            self.procs[name] = subprocess.Popen(cmd, env=env, stdout=fh,
                                                stderr=subprocess.STDOUT)
        # whole or not at all: a reader never sees the file half written
        partial = self.pids_file.with_name(self.pids_file.name + '.part')
        partial.write_text(json.dumps(self.pids()))
        os.replace(partial, self.pids_file)

    def _where(self, name: str) -> Where:
        return self.placement.where(self.groups[name][0].fqn)

    def start_all(self, robots: Iterable[str] | None = None) -> None:
        """Start every process (of ``robots`` and the site's; None: all), in table order."""
        keep = None if robots is None else set(robots)
        for name, (where, cmd) in self.links.items():
            cmd, env = list(cmd), dict(self.env)
            if self.launcher is not None:
                cmd, env = self.launcher(where, cmd, env)
            with open(self.logs / f'{name}.log', 'w') as fh:
                self.link_procs[name] = subprocess.Popen(cmd, env=env, stdout=fh,
                                                         stderr=subprocess.STDOUT)
        for name, nodes in self.groups.items():
            if keep is None or any(p.robot is None or p.robot in keep for p in nodes):
                self.start(name)

    def _holds_sim(self, name: str) -> bool:
        return any(p.entry.name == 'sim' for p in self.groups[name])

    def check(self, now: float) -> tuple[list[str], bool]:
        """Look for exited processes at sim time ``now`` [s]; start them again if ``respawn``.

        :returns: the nodes started again (every node of a restarted group), and whether the
            simulator runs (True when no process of this core holds it).
        """
        restarted: list[str] = []
        for name, proc in self.link_procs.items():
            code = proc.poll()
            if code is not None and not any(f['pid'] == proc.pid for f in self.faults):
                self.faults.append({'node': name, 'nodes': [], 'pid': proc.pid,
                                    'exit_code': code, 'sim_time_s': round(now, 3),
                                    'respawned': False})
                self.log(f'{name} (pid {proc.pid}) exited with status {code} at {now:.2f} s '
                         'sim')
        for name, proc in list(self.procs.items()):
            code = proc.poll()
            if code is None or any(f['pid'] == proc.pid for f in self.faults):
                continue
            nodes = [p.fqn for p in self.groups[name]]
            again = (self.respawn and not self._holds_sim(name)
                     and all(self.respawns[n] < RESPAWN_LIMIT for n in nodes))
            self.faults.append({'node': nodes[0] if len(nodes) == 1 else name, 'nodes': nodes,
                                'pid': proc.pid, 'exit_code': code,
                                'sim_time_s': round(now, 3), 'respawned': again})
            self.log(f'{name} (pid {proc.pid}) exited with status {code} at {now:.2f} s sim'
                     + ('; starting it again' if again else ''))
            if again:
                self.respawns.update(nodes)
                self.start(name)
                restarted += nodes
        sims = [n for n in self.procs if self._holds_sim(n)]
        return restarted, all(self.procs[n].poll() is None for n in sims)

    def exited(self) -> dict[str, int]:
        """The processes (and links) that have exited now, by name, with their exit status."""
        return {name: code for name, proc in {**self.link_procs, **self.procs}.items()
                if (code := proc.poll()) is not None}

    def pids(self) -> dict[str, int]:
        """The pid of each node's current process, by its full name."""
        return {p.fqn: proc.pid for name, proc in self.procs.items() for p in self.groups[name]}

    def stop(self) -> None:
        """SIGINT to every node's process, then to the links; SIGKILL for any that lingers."""
        stop_processes(list(self.procs.values()), sig=signal.SIGINT, timeout=10.0)
        stop_processes(list(self.link_procs.values()), sig=signal.SIGINT, timeout=5.0)
