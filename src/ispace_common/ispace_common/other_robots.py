"""The other robots of a fleet as an NC sees them (no ROS): its traffic schemes, their motion.

An NC sees the other robots only as poses in the frames that reach it. The planner's
traffic rules and control's safety filter both take their velocities from
:class:`MotionEstimate`, a sliding-window estimate. Positions in metres, times in seconds.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

# How an NC keeps clear of the other robots (the planner's and control's ``traffic``):
# 'rules' (swept discs in the field, keep right, yield: ispace_planner.right_of_way),
# 'filter' (the field on the static workspace, the others cleared from the map; control's
# safety filter keeps the distance: ispace_control.safety_filter), 'none' (the edge map as
# it is: the others are obstacles only through their edges, the paper's Sec. VI.F).
TRAFFIC_SCHEMES = ('rules', 'filter', 'none')
# [m/s] traffic filter: a robot slower than this stands (parked, or stopped by another): it is
# an obstacle of the planner's field, and the safety filter does not keep right of it.
STANDING_SPEED = 0.03


@dataclass
class MotionEstimate:
    """Each other robot's velocity, from its poses over the last ``window`` seconds.

    :param window: the span of poses kept [s]; ``min_span`` the least span that gives a
        velocity (shorter: zero) [s]; a robot unseen for ``forget`` seconds is dropped.
    """

    window: float = 0.5
    min_span: float = 0.15
    forget: float = 1.0
    _tracks: dict[int, deque[tuple[float, float, float]]] = field(default_factory=dict)

    def update(self, t: float, robots: list[tuple[int, float, float]]) -> dict[
            int, tuple[float, float]]:
        """Take the robots (marker id, x, y) seen at time ``t`` [s]; their (vx, vy) [m/s]."""
        out: dict[int, tuple[float, float]] = {}
        for marker_id, x, y in robots:
            track = self._tracks.setdefault(marker_id, deque())
            if track and t < track[-1][0]:
                track.clear()  # time went back (a new run, a replayed bag)
            track.append((t, x, y))
            while track and t - track[0][0] > self.window:
                track.popleft()
            t0, x0, y0 = track[0]
            span = t - t0
            out[marker_id] = ((x - x0) / span, (y - y0) / span) if span >= self.min_span else (
                0.0, 0.0)
        for marker_id in [k for k, tr in self._tracks.items() if t - tr[-1][0] > self.forget]:
            del self._tracks[marker_id]
        return out
