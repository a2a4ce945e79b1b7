"""The vocabulary of the run graph: an entry (a node of the loop) and its placed copies.

An :class:`Entry` says what a node is and how it is wired: its class, its console script,
its topics (templates: ``{ns}`` a robot's namespace, ``{image}`` the uplink's transport
suffix), how its parameters follow from the run's options, and its stage's callbacks. A
:class:`Placed` entry is one node of a run (a site node, or one robot's NC node). The table
itself is :mod:`ispace_bringup.graph`.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal, NamedTuple

from ispace_evaluation.latency import Stage
from ispace_sim.world import RobotSpec, World

if TYPE_CHECKING:
    from ispace_bringup.config import RunConfig

# 'site': once, at the site (the simulator or robot, the camera); 'ugv': once per robot of
# the site, in its namespace; 'shared': once per site at the NC, shared by its robots' NCs.
Scope = Literal['site', 'ugv', 'shared']
Parameters = dict[str, Any]

# What the uplink carries, as the suffix of the camera topic it relays.
IMAGE_SUFFIX = {'compressed': '/compressed', 'raw': ''}


def topic_name(template: str, *, robot: str | None, transport: str = 'compressed') -> str:
    """The topic name of a template for one robot (None: a topic without ``{ns}``).

    :param transport: what the uplink carries, ``compressed`` or ``raw``; only the names of
        the relayed image topics depend on it.
    """
    return template.format(ns=f'/{robot}' if robot is not None else '',
                           image=IMAGE_SUFFIX[transport])


@dataclass(frozen=True)
class NodeSetup:
    """What a parameter builder sees: the run's options, its world and the node's place."""

    config: RunConfig
    world: World
    world_file: Path
    entry: Entry
    robot: RobotSpec | None  # None for a site node

    @property
    def sim_time(self) -> bool:
        """Whether the node follows /clock itself (paced runs and processes)."""
        # In lockstep the runner hands every node's clock to one shared time source instead.
        return self.config.realtime or self.config.processes

    @property
    def ugv(self) -> RobotSpec:
        """The robot of an NC node."""
        if self.robot is None:
            raise ValueError(f'{self.entry.name} is a site node: it has no robot')
        return self.robot

    def topic(self, role: str) -> str:
        """The resolved name of this node's input or output ``role``."""
        rid = self.robot.id if self.robot is not None else None
        return topic_name(self.entry.template(role), robot=rid, transport=self.config.transport)


Builder = Callable[[NodeSetup], Parameters]


@dataclass(frozen=True)
class Entry:
    """One node of the loop.

    :param name: the node's name (``/name`` or ``/<robot>/name``); also its stage's name.
    :param cls: ``module:Class``; the module holds the node's ``PARAMS`` specs.
    :param script: the console script that runs the node in a process of its own.
    :param scope: ``site`` (once, at the site), ``ugv`` (once per robot, in its namespace)
        or ``shared`` (once, at the NC, for every robot of the site).
    :param parameters: the node's parameters for a run (before any parameter file).
    :param inputs: role -> topic template of what the node subscribes.
    :param outputs: role -> topic template of what the node publishes (roles are unique
        across an entry's inputs and outputs).
    :param work: the callbacks of its stage's work, by the last part of the topic they take
        (or ``timer``); empty: not a stage of the latency accounting.
    :param command_path: whether its stage lies between a frame and the command it gives.
    :param in_process: extra parameters when the node runs in the run's own process.
    :param takes_name: the class is generic and takes its node name as first argument.
    :param host: the host it runs on when the site and the NC are apart: ``site`` or ``nc``
        (None: by its scope, a site node at the site, a UGV's node at the NC).
    :param managed: a lifecycle node (``ispace_common.lifecycle``): the run starts it
        unconfigured and drives it active, before sim time 0 in one process, through its
        robot's lifecycle manager in processes (and again after a restart).
    :param manager: its robot's lifecycle manager: a process of its own wherever the nodes
        are processes; a run in one process drives the transitions itself instead.
    """

    name: str
    cls: str
    script: str
    scope: Scope
    parameters: Builder
    inputs: Mapping[str, str] = field(default_factory=dict)
    outputs: Mapping[str, str] = field(default_factory=dict)
    work: tuple[str, ...] = ()
    command_path: bool = True
    in_process: Mapping[str, Any] = field(default_factory=dict)
    takes_name: bool = False
    host: Literal['site', 'nc'] | None = None
    managed: bool = False
    manager: bool = False

    @property
    def at_site(self) -> bool:
        """Whether it runs at the site (beside the simulator or robot and the camera)."""
        return self.host == 'site' if self.host is not None else self.scope == 'site'

    @property
    def per_robot(self) -> bool:
        """Whether it is placed once per robot (else once per site, without a robot)."""
        return self.scope == 'ugv'

    @property
    def module(self) -> str:
        """The module of the node's class (and of its ``PARAMS``)."""
        return self.cls.split(':', 1)[0]

    def template(self, role: str) -> str:
        """The topic template of one of the node's input or output roles."""
        return {**self.inputs, **self.outputs}[role]

    def load(self) -> type[Any]:
        """The node's class, imported now."""
        cls: type[Any] = getattr(importlib.import_module(self.module), self.cls.split(':', 1)[1])
        return cls

    def default(self, parameter: str) -> Any:
        """The default of one of the node's declared parameters (its ``PARAMS`` spec)."""
        for spec in importlib.import_module(self.module).PARAMS:
            if spec.name == parameter:
                return spec.default
        raise KeyError(f'{self.cls} declares no parameter {parameter!r}')


class Placed(NamedTuple):
    """An entry placed in the graph: a site node, or an NC node of one robot."""

    entry: Entry
    robot: str | None

    @property
    def namespace(self) -> str:
        """The node's namespace without its leading slash ('' for a site node)."""
        return self.robot or ''

    @property
    def fqn(self) -> str:
        """The fully qualified node name, the key of its parameters."""
        return f'/{self.robot}/{self.entry.name}' if self.robot else f'/{self.entry.name}'

    def stage(self) -> Stage:
        """The node as a stage of the latency figures (its work callbacks)."""
        return Stage(self.entry.name, self.fqn, self.entry.work, self.entry.command_path)

    def value(self, params: Mapping[str, Mapping[str, Any]], name: str) -> Any:
        """The node's parameter ``name`` in a run: the run's value, else its declared default."""
        values = params.get(self.fqn, {})
        return values[name] if name in values else self.entry.default(name)

    def topics(self, side: Literal['inputs', 'outputs'], *, robots: Sequence[str],
               transport: str) -> list[str]:
        """The node's input or output topic names (a site node's for every robot)."""
        templates = self.entry.inputs if side == 'inputs' else self.entry.outputs
        out = []
        for template in templates.values():
            if '{ns}' not in template:
                out.append(topic_name(template, robot=None, transport=transport))
            else:
                for rid in [self.robot] if self.robot is not None else robots:
                    out.append(topic_name(template, robot=rid, transport=transport))
        return out
