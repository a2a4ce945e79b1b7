"""The whole loop of one UGV (sim, camera, uplink, perception, planner, control, downlink).

``run(config)`` builds the graph of :mod:`ispace_bringup.graph`, drives it until the UGV
arrives, the time limit passes or the planner reports the goal unreachable, and writes the
results folder. Three ways to drive it:

- lockstep (the default): every node in this process on one executor; the simulation is
  stepped once, then every callback that became ready is run before the next step. Rclpy
  delivers a message between nodes of one Context inside ``publish`` (latched samples that
  readers joined late are awaited before the first step), so the order of
  callbacks and the sim time of every message are the same on a slow or a busy machine:
  processing time does not leak into sim time (it counts as zero sim time), and the same
  seed gives the same figures.
- ``realtime``: the same nodes, the sim paced to the wall clock (real_time_factor 1).
- ``processes``: every node in its own process (``ispace-sim``, ...), talking over DDS on a
  private domain with ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``; the sim paces to the wall
  clock, and this process only watches and publishes the goal.
- ``split``: as ``processes``, with the site and the NC on two hosts joined only by Zenoh
  (``ispace_zenoh.split_runner``, found by its entry point).

The robots are those of the world's ``robots:`` list. Only one robot is driven yet: a world
with more than one is refused with a :class:`RunError` (exit status 2) before any node
starts, while the graph and the parameters are built for every robot.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from importlib.metadata import entry_points
from pathlib import Path
from typing import Any

from ispace_bringup.config import (
    RunConfig,
    RunError,
    prepare_out,
    prepare_world,
    with_world_camera,
)
from ispace_bringup.run_parameters import node_parameters

__all__ = ['RunConfig', 'RunError', 'run']

# The entry-point group of the ``--split`` runners (name: the way, e.g. netns).
SPLITS_GROUP = 'ispace.splits'


def _fresh(out: Path) -> bool:
    """Whether ``out`` is absent or an empty folder (a refused run may then clean it)."""
    return not out.exists() or (out.is_dir() and next(out.iterdir(), None) is None)


def _undo(out: Path, *, existed: bool) -> None:
    """Leave no trace of a refused run in a fresh folder: its world.yaml, its new folder."""
    (out / 'world.yaml').unlink(missing_ok=True)
    if not existed:
        try:
            out.rmdir()
        except OSError:
            pass


def _split_runner(way: str) -> Callable[..., dict[str, Any]]:
    """The runner of ``--split WAY``, from the entry points ``ispace.splits`` (ispace_zenoh).

    :raises RunError: no installed package gives it.
    """
    for ep in entry_points(group=SPLITS_GROUP, name=way):
        runner: Callable[..., dict[str, Any]] = ep.load()
        return runner
    raise RunError(f'--split {way}: no runner installed (package ispace_zenoh)')


def run(config: RunConfig, *, log: Callable[[str], None] = print,
        on_step: Callable[[Any], None] | None = None) -> dict[str, Any]:
    """Run the loop and write the results folder; the summary dict (see README.md).

    :param on_step: in-process runs only: called with the
        :class:`~ispace_bringup.runners.Live` run after every step (a test's faults).

    :raises RunError: a bad option, world or parameter (nothing has run).
    """
    from ispace_bringup.process_runner import run_processes
    from ispace_bringup.runners import run_in_process

    if config.split is not None and not config.processes:  # a split run is one of processes
        config = replace(config, processes=True)
    existed, fresh = Path(config.out).exists(), _fresh(Path(config.out))
    out = prepare_out(config)
    try:
        world, world_file = prepare_world(config, out)
        config = with_world_camera(config, world)
        params = node_parameters(config, world_file)
    except Exception:
        if fresh:
            _undo(out, existed=existed)
        raise
    if config.processes:
        if on_step is not None:
            raise ValueError('on_step needs an in-process run')
        if config.split is not None:
            return _split_runner(config.split)(config, world, params=params, out=out, log=log)
        return run_processes(config, world, params=params, out=out, log=log)
    return run_in_process(config, world, params=params, out=out, log=log, on_step=on_step)
