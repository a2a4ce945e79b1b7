"""The parameters of every node of a run, from its config and its world.

The nodes come from the graph table (:mod:`ispace_bringup.graph`), each robot's NC nodes
with its NC preset; a parameter file (``--params``) may add to or change any node's
parameters except those the run itself must set, and what the links' settings imply follows
the links as the file left them (:mod:`ispace_bringup.timing`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from importlib import import_module
from pathlib import Path
from typing import Any

from ispace_sim.world import World, load_world

from ispace_bringup.camera_array import CameraSpecError, array_parameters
from ispace_bringup.config import RunConfig, RunError
from ispace_bringup.entries import NodeSetup
from ispace_bringup.graph import expand, place
from ispace_bringup.nc import nc_profile
from ispace_bringup.params_file import checked_params
from ispace_bringup.timing import Link, Links, derived_parameters

# Parameters the run itself must set: a parameter file cannot change them.
_RUN_OWNED = ('world', 'lockstep', 'real_time_factor', 'use_sim_time', 'clock_period',
              'input_topic', 'output_topic', 'message_type', 'use_stamped_cmd_vel',
              'command_latency')


def node_parameters(config: RunConfig, world_file: Path) -> dict[str, dict[str, Any]]:
    """The parameters of every node of the run, by fully qualified node name, in graph order.

    Every robot of the world gets its NC nodes' parameters.
    """
    world = load_world(world_file)
    params: dict[str, dict[str, Any]] = {}
    for placed in expand([r.id for r in world.robots], edge_at_site=config.edge_at_site):
        robot = world.robot(placed.robot) if placed.robot is not None else None
        setup = NodeSetup(config, world, world_file, placed.entry, robot)
        params[placed.fqn] = placed.entry.parameters(setup)
        if placed.entry.managed:  # the run drives it active (entries.Entry.managed)
            params[placed.fqn]['autostart'] = False
        if placed.robot is not None:
            # the NC's preset; an option given on the command line wins over it
            preset = dict(nc_profile(config.nc).params.get(placed.entry.name, {}))
            if config.compensation is not None:
                preset.pop('compensation', None)
            params[placed.fqn].update(preset)
    try:
        cameras = array_parameters(config.cameras, world, world_file.parent)
    except CameraSpecError as exc:
        raise RunError(str(exc)) from None
    if cameras is not None:  # one tiled stream to every NC, fused in each perception
        for placed in expand([r.id for r in world.robots], edge_at_site=config.edge_at_site):
            if placed.entry.name in ('camera', 'perception'):
                params[placed.fqn].update(cameras[placed.entry.name == 'perception'])
    if config.params_file is not None:
        # Checked against every node's specs first: a typo or bad value names the file.
        specs = {p.fqn: import_module(p.entry.module).PARAMS
                 for p in expand([r.id for r in world.robots], edge_at_site=config.edge_at_site)}
        from_file = checked_params(config.params_file, specs)
        for name in params:
            user = from_file[name]
            # The run's own options win over the file where both set a parameter.
            keep = {k: params[name][k] for k in _RUN_OWNED if k in params[name]}
            params[name] = {**params[name], **user, **keep}
        # control's predictor models the robot's watchdog: a file that changes the sim's
        # follows through to control, unless it sets control's own
        nodes = expand([r.id for r in world.robots], edge_at_site=config.edge_at_site)
        sim = next(n.fqn for n in nodes if n.entry.name == 'sim')
        if 'cmd_timeout' in from_file[sim]:
            for n in nodes:
                if n.entry.name == 'control' and 'cmd_timeout' not in from_file[n.fqn]:
                    params[n.fqn]['cmd_timeout'] = from_file[sim]['cmd_timeout']
        # the links as the file left them: what follows from them follows (the one rule),
        # unless the file sets it itself
        robots = [r.id for r in world.robots]
        for fqn, values in derived_parameters(
                run_links(params, robots),
                config.commanding(), sim=sim).items():
            params[fqn].update({k: v for k, v in values.items()
                                if k not in from_file[fqn] or k in _RUN_OWNED})
    check_goal_spacing(world, params)
    return params


def run_links(params: Mapping[str, Mapping[str, Any]],
              robots: Sequence[str]) -> dict[str, Links]:
    """Each robot's links as its relays' parameters set them (``uplink``, ``downlink``)."""
    out: dict[str, Links] = {}
    for rid in robots:
        def link(name: str, rid: str = rid) -> Link:
            relay = place(name, robot=rid)
            return Link(*(float(relay.value(params, k)) for k in ('delay', 'jitter', 'loss')))
        out[rid] = Links(link('uplink'), link('downlink'))
    return out


def grid_resolution(world: World, params: dict[str, dict[str, Any]]) -> float:
    """The cell of the edge maps [m]: an array's, a calibration's, else an ideal pixel."""
    from ispace_perception.top_down import grid_cell  # the perception kernels on demand

    first = world.robots[0].id
    cell = float(place('perception', robot=first).value(params, 'grid_resolution'))
    calibration = str(place('perception', robot=first).value(params, 'calibration') or '')
    width_px = int(params[place('camera', robot=first).fqn]['width_px'])
    return cell or grid_cell(calibration, world.width, width_px)


def check_goal_spacing(world: World, params: dict[str, dict[str, Any]]) -> None:
    """Refuse two goals so close that a robot standing on one covers the other for good.

    A planner takes a goal within another robot's disc (its radius plus ``robot_margin``,
    grown by the own body and ``clearance_margin``, one cell more) as covered and yields,
    until the goal is ``goal_hysteresis`` clear; a robot arrived on a goal that near would
    keep the other yielding for ever.

    :raises RunError: naming both robots and the distance needed.
    """
    robots = world.robots
    cell = grid_resolution(world, params)
    for j, b in enumerate(robots):
        for a in robots[:j]:
            if a.goal is None or b.goal is None:
                continue
            need = 0.0
            for me, other in ((a, b), (b, a)):
                planner = place('planner', robot=me.id)
                need = max(need, me.body_radius + other.body_radius + cell + sum(
                    float(planner.value(params, k))
                    for k in ('robot_margin', 'clearance_margin', 'goal_hysteresis')))
            gap = math.dist(a.goal, b.goal)
            if gap < need:
                raise RunError(
                    f'the goals of {a.id} and {b.id} are {gap:.3f} m apart, less than '
                    f"{need:.3f} m (their body radii, the planner's robot_margin, "
                    'clearance_margin and goal_hysteresis and a cell): one standing on its '
                    'goal would keep the other yielding')
