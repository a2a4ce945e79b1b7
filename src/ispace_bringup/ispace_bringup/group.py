"""``ispace-group``: several nodes of the graph in one process, on one executor.

A process group of a placement (:mod:`ispace_bringup.placement`): the run core writes a spec
(YAML: the graph's variant, then each node's name, robot, remappings and parameters) and
starts this with ``--spec FILE``. The nodes are built in table order on one Context; the
nodes that follow sim time on the same ``/clock`` share one time source, so the process
takes each ``/clock`` tick once, not once per node. A node's name must be one of the graph
table's: a spec names nodes, never code. SIGINT or SIGTERM ends it cleanly.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import yaml

from ispace_bringup.entries import Placed

CLOCK = '/clock'


class SpecError(ValueError):
    """A spec that does not describe nodes of the graph."""


def _mapping(value: Any, what: str) -> dict[str, Any]:
    if not isinstance(value, dict) or not all(isinstance(k, str) for k in value):
        raise SpecError(f'{what}: a mapping with string keys is needed')
    return value


def load_spec(text: str) -> list[tuple[Placed, dict[str, Any], dict[str, str]]]:
    """The nodes of a spec: each placed entry, its parameters and its remappings.

    :raises SpecError: not a spec, a node that is not the graph table's, a robot where the
        entry has none (or none where it needs one), or a node named twice.
    """
    from ispace_bringup.graph import graph

    try:
        data = _mapping(yaml.safe_load(text), 'the spec')
    except yaml.YAMLError as exc:
        raise SpecError(f'the spec is not YAML: {exc}') from exc
    entries = {e.name: e for e in graph(edge_at_site=bool(data.get('edge_at_site', False)))}
    nodes = data.get('nodes')
    if not isinstance(nodes, list) or not nodes:
        raise SpecError('the spec has no nodes')
    out: list[tuple[Placed, dict[str, Any], dict[str, str]]] = []
    seen: set[str] = set()
    for item in nodes:
        item = _mapping(item, 'a node')
        name, robot = item.get('name'), item.get('robot')
        if name not in entries:
            raise SpecError(f'{name!r} is not a node of the graph ({", ".join(entries)})')
        entry = entries[name]
        if (robot is None) == entry.per_robot or (
                robot is not None and not (isinstance(robot, str) and robot.isidentifier())):
            raise SpecError(f'{name}: robot {robot!r} does not fit its scope {entry.scope}')
        placed = Placed(entry, robot)
        if placed.fqn in seen:
            raise SpecError(f'{placed.fqn} is named twice')
        seen.add(placed.fqn)
        remaps = _mapping(item.get('remaps') or {}, f'{placed.fqn} remaps')
        if not all(isinstance(v, str) for v in remaps.values()):
            raise SpecError(f'{placed.fqn} remaps: topic names are strings')
        out.append((placed, dict(_mapping(item.get('parameters') or {},
                                          f'{placed.fqn} parameters')), remaps))
    return out


def build_group(spec: Sequence[tuple[Placed, dict[str, Any], dict[str, str]]],
                context: Any) -> list[Any]:
    """Build every node of a spec on ``context``, in its order; the nodes.

    A node on sim time whose ``/clock`` an earlier node already takes has its clock follow
    that node's time source instead (its own ``use_sim_time`` off).
    """
    from ispace_common.rclpy_shim import share_time_source

    from ispace_bringup.core import build_node, remap_args

    owners: dict[str, Any] = {}  # the /clock topic -> the node whose time source takes it
    nodes = []
    for placed, values, remaps in spec:
        clock = remaps.get(CLOCK, CLOCK)
        follow = owners.get(clock) if values.get('use_sim_time') else None
        own = {**values, 'use_sim_time': False} if follow is not None else values
        args = ['--ros-args', *remap_args(remaps)] if remaps else None
        node = build_node(placed, own, context, services=True, in_process=False,
                          cli_args=args)
        nodes.append(node)
        if follow is not None:
            share_time_source(follow, node.get_clock())
        elif values.get('use_sim_time') and placed.entry.name != 'sim':
            owners[clock] = node
    return nodes


def main(argv: Sequence[str] | None = None) -> int:
    """Console script ``ispace-group``: spin the nodes of ``--spec FILE`` until a signal."""
    import rclpy
    from ispace_common.executors import OrderedExecutor
    from ispace_common.params import ParameterError
    from ispace_common.signals import stop_on_signals, stop_requested
    from rclpy.context import Context

    parser = argparse.ArgumentParser(prog='ispace-group', description=__doc__.split('\n')[0])
    parser.add_argument('--spec', required=True, type=Path, help="the group's nodes (YAML)")
    args = parser.parse_args(list(argv) if argv is not None else
                             rclpy.utilities.remove_ros_args(sys.argv)[1:])
    try:
        spec = load_spec(args.spec.read_text())
    except (OSError, SpecError) as exc:
        print(f'error: --spec {args.spec}: {exc}', file=sys.stderr)
        return 2
    context = Context()
    rclpy.init(args=[], context=context)
    # the kept wait set: one tick of /clock wakes every node of the group's waits
    executor = OrderedExecutor(context=context)
    nodes: list[Any] = []
    try:
        with stop_on_signals():
            try:
                nodes = build_group(spec, context)
            except ParameterError as exc:
                print(f'error: {exc}', file=sys.stderr)
                return 2
            for node in nodes:
                executor.add_node(node)
            while not stop_requested() and context.ok():
                executor.spin_once(timeout_sec=0.1)
    finally:
        executor.shutdown()
        for node in reversed(nodes):
            node.destroy_node()
        rclpy.try_shutdown(context=context)
    return 0


def spec_text(nodes: Sequence[Placed], params: Mapping[str, Mapping[str, Any]],
              remaps: Mapping[str, Mapping[str, str]], *, edge_at_site: bool) -> str:
    """The spec of a group of ``nodes`` (what :func:`load_spec` reads)."""
    return yaml.safe_dump({'edge_at_site': edge_at_site, 'nodes': [
        {'name': p.entry.name, 'robot': p.robot, 'remaps': dict(remaps.get(p.fqn, {})),
         'parameters': dict(params[p.fqn])} for p in nodes]})


if __name__ == '__main__':
    sys.exit(main())
