"""What a run has seen of its UGV so far, and when the run ends (no ROS imports).

The monitor fills a :class:`RunState` from the loop's topics; the runners ask
:func:`finished` after every step; the results are written from the state at the end.
"""

from __future__ import annotations

import math
from array import array
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, overload

import numpy as np
from ispace_common.signals import stop_requested
from numpy.typing import NDArray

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


class SampleLog:
    """The run's samples, nine doubles each in one flat ``array`` (a long run stays small).

    Behaves as a read-only list of :class:`Sample` that can be appended to: ``len``,
    indexing (negative too), iteration. A sample without an estimate keeps NaN in its
    place and reads back as ``est=None``.
    """

    WIDTH = 9  # t, x, y, theta, est x, y, theta, cmd v, omega

    def __init__(self) -> None:
        self._data = array('d')

    def append(self, s: Sample) -> None:
        """Add one sample at the end."""
        est = s.est if s.est is not None else (math.nan, math.nan, math.nan)
        self._data.extend((s.t, s.x, s.y, s.theta, *est, *s.cmd))

    def __len__(self) -> int:
        return len(self._data) // self.WIDTH

    @overload
    def __getitem__(self, i: int) -> Sample: ...
    @overload
    def __getitem__(self, i: slice) -> list[Sample]: ...

    def __getitem__(self, i: int | slice) -> Sample | list[Sample]:
        if isinstance(i, slice):
            return [self[k] for k in range(*i.indices(len(self)))]
        n = len(self)
        k = i + n if i < 0 else i
        if not 0 <= k < n:
            raise IndexError('sample index out of range')
        t, x, y, th, ex, ey, eth, v, w = self._data[k * self.WIDTH:(k + 1) * self.WIDTH]
        est = None if math.isnan(ex) else (ex, ey, eth)
        return Sample(t, x, y, th, est, (v, w))

    def __iter__(self) -> Iterator[Sample]:
        return (self[k] for k in range(len(self)))

    def table(self) -> NDArray[np.float64]:
        """A copy of every sample as an (n, 9) array, columns in :class:`Sample` order."""
        return np.array(self._data, dtype=np.float64).reshape(-1, self.WIDTH)


class StampTimes(Mapping[int, tuple[float, float]]):
    """Capture stamp [ns] -> (sim, wall) time [s] of its first arrival at one stage.

    Three flat arrays in arrival order (a long run stays small); a copy of a stamp seen
    among the last :data:`RECENT` (a command sent twice, a re-delivery) is not added again.
    Lookups build a full index once, for the figures at the end of the run.
    """

    RECENT = 256

    def __init__(self) -> None:
        self._keys = array('q')
        self._sim = array('d')
        self._wall = array('d')
        self._recent: dict[int, None] = {}
        self._index: dict[int, int] | None = None

    def add(self, key: int, sim: float, wall: float) -> None:
        """Note ``key``'s arrival, unless it was seen lately."""
        if key in self._recent:
            return
        self._recent[key] = None
        if len(self._recent) > self.RECENT:
            del self._recent[next(iter(self._recent))]
        self._keys.append(key)
        self._sim.append(sim)
        self._wall.append(wall)
        self._index = None

    def _full(self) -> dict[int, int]:
        if self._index is None:
            index: dict[int, int] = {}
            for k, key in enumerate(self._keys):
                index.setdefault(key, k)  # the first arrival
            self._index = index
        return self._index

    def __getitem__(self, key: int) -> tuple[float, float]:
        k = self._full()[key]
        return self._sim[k], self._wall[k]

    def __iter__(self) -> Iterator[int]:
        return iter(self._full())

    def __len__(self) -> int:
        return len(self._full())


class TickTimes(Mapping[int, float]):
    """Sim time [ns] of a /clock tick -> a wall time [s] noted at it (the newest note wins).

    Two flat arrays (a tick every 10 ms for a long run stays small); lookups build a full
    index once, for the figures at the end of the run.
    """

    def __init__(self) -> None:
        self._keys = array('q')
        self._values = array('d')
        self._index: dict[int, int] | None = None

    def __setitem__(self, key: int, value: float) -> None:
        self._keys.append(key)
        self._values.append(value)
        self._index = None

    def _full(self) -> dict[int, int]:
        if self._index is None:
            self._index = {key: k for k, key in enumerate(self._keys)}  # the newest note
        return self._index

    def __getitem__(self, key: int) -> float:
        return self._values[self._full()[key]]

    def __iter__(self) -> Iterator[int]:
        return iter(self._full())

    def __len__(self) -> int:
        return len(self._full())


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
    samples: SampleLog = field(default_factory=SampleLog)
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
    plan_points: int | None = None  # N_p of the first plan (a path-tracking NC's ideal path)
    robot_collisions: int = 0  # of ``collisions``, those with another robot
    arrived_at: float | None = None  # [s] of sim time, the first sample within tolerance
    max_speed: float = 0.45  # [m/s], the NC's speed limit (a stall is slower than a fifth)
    body_radius: float = 0.12  # [m]
    # the runner's figures of this robot's NC, added to its entry of the summary's robots
    figures: dict[str, object] = field(default_factory=dict)


def finished(state: RunState, config: RunConfig, *, now: float) -> str | None:
    """Why a run of one robot ends at sim time ``now`` [s], or None (:func:`finished_all`)."""
    return finished_all({'': state}, config, now=now)


def arrived(state: RunState, config: RunConfig) -> bool:
    """Whether the robot is, or has been, within the goal tolerance (noted in the state)."""
    if state.arrived_at is None and state.samples:
        s = state.samples[-1]
        if math.hypot(s.x - state.goal[0], s.y - state.goal[1]) <= config.goal_tolerance:
            state.arrived_at = s.t
    return state.arrived_at is not None


def unreachable_held(state: RunState, config: RunConfig, *, now: float) -> bool:
    """Whether the planner has said the goal is unreachable for ``unreachable_hold``."""
    return (state.unreachable_since is not None
            and now - state.unreachable_since >= config.unreachable_hold)


def finished_all(states: Mapping[str, RunState], config: RunConfig, *,
                 now: float, goals_at: float = 0.0) -> str | None:
    """Why a run ends at sim time ``now`` [s], or None.

    :param goals_at: the sim time [s] the goals went out: the time limit counts from it (a
        run with processes sends them once every NC is up, however long that took).

    'arrived' once every robot has arrived (one that arrives stops there: control holds
    it), 'unreachable' once every robot not arrived has been unreachable for
    ``unreachable_hold`` (another robot may block a goal for a while) or 'time_limit',
    checked in that order, or 'interrupted' (SIGINT or SIGTERM inside
    :func:`~ispace_common.signals.stop_on_signals`).
    """
    if stop_requested():
        return 'interrupted'
    waiting = [s for s in states.values() if not arrived(s, config)]
    if not waiting:
        return 'arrived'
    if all(unreachable_held(s, config, now=now) for s in waiting):
        return 'unreachable'
    if now - goals_at >= config.time_limit:
        return 'time_limit'
    return None
