"""What a run has seen of its UGV so far, and when the run ends (no ROS imports).

The monitor fills a :class:`RunState` from the loop's topics; the runners ask
:func:`finished` after every step; the results are written from the state at the end.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from ispace_bringup.signals import stop_requested

if TYPE_CHECKING:
    from ispace_bringup.config import RunConfig

Field = tuple[NDArray[np.float32], NDArray[np.float32]]


@dataclass
class Sample:
    """One ground-truth sample of the run (sim time [s], poses [m, rad], command)."""

    t: float
    x: float
    y: float
    theta: float
    est: tuple[float, float, float] | None
    cmd: tuple[float, float]


@dataclass
class RunState:
    """The evaluation side of a run (never part of the NC).

    :param goal: the UGV's goal [m].
    :param start: the UGV's start position [m], where the ideal path begins.
    :param resolution: metres per camera pixel (and per cell of the edge map).
    """

    goal: tuple[float, float]
    start: tuple[float, float]
    resolution: float
    samples: list[Sample] = field(default_factory=list)
    estimate: tuple[float, float, float] | None = None  # the NC's newest pose estimate
    delivered: tuple[float, float] = (0.0, 0.0)  # the newest command the robot received
    first_command_t: float | None = None  # [s] of sim time
    commands: int = 0
    frames: int = 0
    collisions: int = 0
    reachable: bool | None = None
    unreachable_since: float | None = None  # [s] of sim time
    origin: tuple[float, float] = (0.0, 0.0)  # [m], the first edge map's lower-left corner
    first_edges: NDArray[np.bool_] | None = None
    last_edges: NDArray[np.bool_] | None = None
    first_field: Field | None = None
    last_field: Field | None = None
    last_frame: NDArray[np.uint8] | None = None
    ideal: NDArray[np.float64] | None = None  # [m], the ideal path, once the first field is in


def finished(state: RunState, config: RunConfig, *, now: float) -> str | None:
    """Why the run ends at sim time ``now`` [s], or None.

    'arrived' (the newest sample is within the goal tolerance), 'unreachable' (the planner
    has said so for ``unreachable_hold``) or 'time_limit', checked in that order, or
    'interrupted' (SIGINT or SIGTERM inside :func:`~ispace_bringup.signals.stop_on_signals`).
    """
    if stop_requested():
        return 'interrupted'
    if state.samples:
        s = state.samples[-1]
        if math.hypot(s.x - state.goal[0], s.y - state.goal[1]) <= config.goal_tolerance:
            return 'arrived'
    if (state.unreachable_since is not None
            and now - state.unreachable_since >= config.unreachable_hold):
        return 'unreachable'
    if now >= config.time_limit:
        return 'time_limit'
    return None
