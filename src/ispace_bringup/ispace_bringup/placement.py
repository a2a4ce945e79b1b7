"""Where each node of a run goes: a host, and this process, a process of its own or a group's.

A run's nodes are the graph table's entries placed for its robots
(:func:`ispace_bringup.graph.expand`). A :class:`Placement` gives each a :class:`Where`: the
host it runs on (``site``: beside the simulator or robot and the camera; ``nc``: the network
controller's) and its process: :data:`HERE` (the process that runs the run), a process of its
own, or a process group's (one process for several nodes). Every way of starting the system
is a placement (:func:`placement`) that :class:`ispace_bringup.core.RunCore` starts, watches
and stops; :data:`MODES` is the table of them.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Literal

from ispace_bringup.entries import Placed

Host = Literal['site', 'nc']
HOSTS: tuple[Host, ...] = ('site', 'nc')
HERE = ''  # the process of the run itself
# How nodes share processes: ``node`` one process each; ``robot`` one process for each robot's
# NC nodes (and one for the site's nodes); ``host`` one process for each host's nodes.
Grouping = Literal['node', 'robot', 'host']
GROUPINGS: tuple[Grouping, ...] = ('node', 'robot', 'host')


@dataclass(frozen=True)
class Where:
    """Where one node runs: its host and its process (:data:`HERE` or a process's name).

    :param grouped: its process is a process group's (``ispace-group``), not its own script's.
    """

    host: Host
    process: str
    grouped: bool = False

    @property
    def here(self) -> bool:
        """Whether it runs in the run's own process."""
        return self.process == HERE


def host_of(placed: Placed) -> Host:
    """The host a node runs on: its entry's, else the site's for a site node."""
    return 'site' if placed.entry.at_site else 'nc'


def process_name(placed: Placed, grouping: Grouping) -> str:
    """The name of the process a node runs in (its log's stem) when nodes get processes.

    :param grouping: ``node``: ``<robot>.<node>`` (``<node>`` for a site node); ``robot``:
        ``<robot>.nc`` for a robot's NC nodes, ``site`` for the site host's (a robot's
        site-host nodes, such as its edge encoder, join the site's); ``host``: the host's name.
    """
    host = host_of(placed)
    if grouping == 'host' or (grouping == 'robot' and (host == 'site' or placed.robot is None)):
        return host
    if grouping == 'robot':
        return f'{placed.robot}.nc'
    return placed.fqn.strip('/').replace('/', '.')


@dataclass(frozen=True)
class Placement:
    """Every node of a run and where it runs, in table order.

    :param mode: the way of starting it (a row of :data:`MODES`).
    """

    mode: str
    slots: tuple[tuple[Placed, Where], ...]

    @property
    def placed(self) -> tuple[Placed, ...]:
        """Every node of the placement."""
        return tuple(p for p, _ in self.slots)

    def here(self) -> tuple[Placed, ...]:
        """The nodes of the run's own process."""
        return tuple(p for p, w in self.slots if w.here)

    def processes(self) -> dict[str, tuple[Placed, ...]]:
        """Each other process's nodes by its name, in the table order of its first node."""
        out: dict[str, list[Placed]] = {}
        for p, w in self.slots:
            if not w.here:
                out.setdefault(w.process, []).append(p)
        return {name: tuple(nodes) for name, nodes in out.items()}

    def where(self, fqn: str) -> Where:
        """Where the node ``fqn`` runs.

        :raises KeyError: it is not a node of the placement.
        """
        for p, w in self.slots:
            if p.fqn == fqn:
                return w
        raise KeyError(f'{fqn} is not a node of this {self.mode} placement')

    def on(self, hosts: Iterable[Host], *, robots: Sequence[str] | None = None) -> Placement:
        """The part of the placement that runs on ``hosts`` (and for ``robots``: None, all).

        A site node (no robot) stays whatever ``robots`` are.
        """
        keep = set(hosts)
        return Placement(self.mode, tuple(
            (p, w) for p, w in self.slots if w.host in keep
            and (robots is None or p.robot is None or p.robot in robots)))

    def rows(self) -> list[tuple[str, str, str]]:
        """The table of it: (node, host, process), ``here`` for the run's own process."""
        return [(p.fqn, w.host, w.process or 'here') for p, w in self.slots]


# Every way of starting the system: (mode, where its nodes' processes are, which hosts run
# on this machine, how the hosts are joined). The first two columns are what
# :func:`placement` makes of a mode; the docs' placement table is this one.
MODES: tuple[tuple[str, str, str, str], ...] = (
    ('lockstep', 'here', 'site and nc', 'one Context, stepped'),
    ('realtime', 'here', 'site and nc', 'one Context, paced'),
    ('live', 'here', 'site and nc', 'one Context, paced, no end'),
    ('processes', 'by grouping', 'site and nc', 'DDS on a private domain'),
    ('split', 'by grouping', 'site and nc, two network namespaces', 'Zenoh over TLS'),
    ('site', 'by grouping', 'site', 'Zenoh over TLS to the nc'),
    ('nc', 'by grouping', 'nc', 'Zenoh over TLS from the site'),
    ('many sites', 'by grouping', 'a site per domain, one nc', 'a Zenoh router'),
)


def placement(placed: Sequence[Placed], *, mode: str, grouping: Grouping | None = None,
              hosts: Iterable[Host] = HOSTS) -> Placement:
    """Place a run's nodes for one way of starting it.

    :param mode: a mode of :data:`MODES`.
    :param grouping: the nodes' processes (None: the mode's own: here in one process, else
        one process each).
    :param hosts: the hosts whose nodes this machine runs (``ispace site``: the site's).
    :raises ValueError: an unknown mode, or a grouping for a mode that runs in one process.
    """
    kinds = {m[0]: m[1] for m in MODES}
    if mode not in kinds:
        raise ValueError(f'{mode!r} is not a way of starting a run ({", ".join(kinds)})')
    if kinds[mode] == 'here' and grouping not in (None, 'host'):
        raise ValueError(f'a {mode} run has every node in its own process: grouping '
                         f'{grouping!r} is for the modes with processes')
    keep = set(hosts)
    slots = []
    for p in placed:
        host = host_of(p)
        if host not in keep:
            continue
        if kinds[mode] == 'here':
            if p.entry.manager:  # one process drives its managed nodes' transitions itself
                continue
            slots.append((p, Where(host, HERE)))
        else:
            way = grouping or 'node'
            slots.append((p, Where(host, process_name(p, way), grouped=way != 'node')))
    return Placement(mode, tuple(slots))
