"""What ``ispace site`` and ``ispace nc`` watch on their own host's graph while they run.

Each end sends its link settings to the other (:mod:`ispace_zenoh.agreement`, latched, over
the bridges) and reads the far end's: settings that differ are a refusal. The site also
sends each robot its goal until that robot has moved (either end may start first), and
keeps every robot's ground truth for the figures it writes with ``--out``.
"""

from __future__ import annotations

import csv
import itertools
import json
import math
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import rclpy
from geometry_msgs.msg import PoseStamped
from ispace_common.frames import MAP_FRAME
from ispace_common.qos import EVENT_QOS, LATCHED_QOS
from nav_msgs.msg import Odometry
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from std_msgs.msg import String, UInt32

from ispace_zenoh.agreement import SETTINGS_TOPICS, differences, encode

GOAL_EVERY = 1.0  # [s] between the site's goals until the robot moves
MOVED = 0.05  # [m] from its start: the NC has the goal
OTHER = {'site': 'nc', 'nc': 'site'}


class DeployWatch:
    """One end's node on its host's ROS domain: settings out and in; the site's goal, truth.

    :param settings: each served UGV's settings (:func:`ispace_zenoh.agreement.link_settings`).
    :param robots: at the site, each robot's (start, goal) [m]; each goal is sent.
    """

    def __init__(self, side: str, domain: int, settings: Mapping[str, Mapping[str, Any]],
                 robots: Mapping[str, tuple[Sequence[float], Sequence[float] | None]] | None
                 = None) -> None:
        self.side = side
        self.settings = dict(settings)
        self.context = Context()
        rclpy.init(args=[], context=self.context, domain_id=domain)
        self.node = rclpy.create_node(f'ispace_{side}_watch', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.mismatch: dict[str, list[str]] = {}
        self.agreed: set[str] = set()
        self._pubs = []
        for rid, own in self.settings.items():
            pub = self.node.create_publisher(String, SETTINGS_TOPICS[side].format(robot=rid),
                                             LATCHED_QOS)
            pub.publish(String(data=encode(own)))
            self._pubs.append(pub)
            self.node.create_subscription(
                String, SETTINGS_TOPICS[OTHER[side]].format(robot=rid),
                lambda msg, rid=rid: self._on_far(rid, msg), LATCHED_QOS)
        self.robots = dict(robots or {})
        self.track: dict[str, list[tuple[float, float, float, float]]] = {r: [] for r in
                                                                          self.robots}
        self.collisions: dict[str, int] = {}
        # the robots whose goal is still sent: those with one that have not moved yet
        self._waiting = {rid for rid, (_, goal) in self.robots.items() if goal is not None}
        self._goal_pubs = {rid: self.node.create_publisher(PoseStamped, f'/{rid}/goal_pose',
                                                           EVENT_QOS) for rid in self._waiting}
        self._last_goal = 0.0
        for rid in self.robots:
            self.node.create_subscription(Odometry, f'/{rid}/ground_truth',
                                          lambda m, rid=rid: self._on_truth(rid, m), 10)
            self.node.create_subscription(
                UInt32, f'/{rid}/collision_count',
                lambda m, rid=rid: self.collisions.__setitem__(rid, int(m.data)), LATCHED_QOS)

    def _on_far(self, robot: str, msg: String) -> None:
        found = differences(self.settings[robot], msg.data)
        if found:
            self.mismatch[robot] = found
        else:
            self.agreed.add(robot)

    def _on_truth(self, robot: str, msg: Odometry) -> None:
        p, q = msg.pose.pose.position, msg.pose.pose.orientation
        t = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        theta = math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y * q.y + q.z * q.z))
        self.track[robot].append((t, p.x, p.y, theta))
        if robot in self._waiting and math.dist((p.x, p.y), self.robots[robot][0][:2]) > MOVED:
            self._waiting.discard(robot)

    def spin(self, seconds: float) -> None:
        """Spin for ``seconds`` of wall time; at the site, send the goals until they are taken."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            if self._waiting and time.monotonic() - self._last_goal >= GOAL_EVERY:
                for rid in sorted(self._waiting):
                    goal = self.robots[rid][1]
                    assert goal is not None  # only robots with a goal wait
                    msg = PoseStamped()
                    msg.header.frame_id = MAP_FRAME
                    msg.pose.position.x, msg.pose.position.y = float(goal[0]), float(goal[1])
                    msg.pose.orientation.w = 1.0
                    self._goal_pubs[rid].publish(msg)
                self._last_goal = time.monotonic()
            self.executor.spin_once(timeout_sec=0.05)

    def write_figures(self, out: Path, tolerance: float) -> dict[str, Any]:
        """``trajectory.csv`` and ``summary.json`` of every robot from its ground truth."""
        out.mkdir(parents=True, exist_ok=True)
        robots: dict[str, Any] = {}
        with open(out / 'trajectory.csv', 'w', newline='') as fh:
            writer = csv.writer(fh)
            writer.writerow(['robot', 't', 'x', 'y', 'theta'])
            for rid, samples in self.track.items():
                for t, x, y, theta in samples:
                    writer.writerow([rid, f'{t:.3f}', f'{x:.5f}', f'{y:.5f}', f'{theta:.5f}'])
                goal = self.robots[rid][1]
                robots[rid] = _figures(samples, goal, tolerance)
                robots[rid]['collisions'] = self.collisions.get(rid)
        summary = {'mode': 'site', 'robots': robots,
                   'reached': bool(robots) and all(r['reached'] for r in robots.values()),
                   'measured_from': 'the site simulator ground truth'}
        (out / 'summary.json').write_text(json.dumps(summary, indent=2) + '\n')
        return summary

    def close(self) -> None:
        """Destroy the node, then the Context."""
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


def _figures(samples: Sequence[tuple[float, float, float, float]],
             goal: Sequence[float] | None, tolerance: float) -> dict[str, Any]:
    """A robot's figures from its ground truth: arrival, time, distances [m, s]."""
    if not samples:
        return {'reached': False, 'samples': 0, 'time_to_goal_s': None,
                'distance_to_goal_m': None, 'path_length_m': 0.0}
    path = sum(math.dist(a[1:3], b[1:3]) for a, b in itertools.pairwise(samples))
    arrived = None
    if goal is not None:
        arrived = next((s[0] - samples[0][0] for s in samples
                        if math.dist(s[1:3], goal[:2]) <= tolerance), None)
    last = samples[-1]
    return {'reached': arrived is not None, 'samples': len(samples),
            'time_to_goal_s': None if arrived is None else round(arrived, 3),
            'distance_to_goal_m': None if goal is None else
            round(math.dist(last[1:3], goal[:2]), 4),
            'path_length_m': round(path, 4)}
