"""Rigid-body simulation of differential-drive UGVs among static obstacles (pymunk).

No ROS imports. Each UGV is a dynamic disc pulled by a kinematic control body through a
pivot joint and a gear joint with bounded force and torque (pymunk's tank example): the
wheels set the control body's velocity, and contacts with walls win over the motors, so a
UGV driven into a wall at full speed stops at it instead of tunnelling through.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pymunk
from ispace_common.geometry import wrap_angle
from ispace_common.kinematics import body_velocity, clip_wheel_speeds, wheel_speeds

from ispace_sim.world import SHOVE_REACH, RobotSpec, World

_ROBOT_TYPE = 1
_OBSTACLE_TYPE = 2
_WALL_TYPE = 3
_WALL_THICKNESS = 0.05  # [m], the workspace boundary walls, outside the floor
SHOVE_STEP = 0.01  # [m] a shove's slide is checked for contacts this often


@dataclass(frozen=True, kw_only=True)
class SimConfig:
    """Simulation settings.

    :param time_step: physics step [s].
    :param cmd_timeout: with no command for this long [s] the wheels brake to zero.
    :param motor_accel: the drive's force bound, as an acceleration of the body [m/s^2];
        a contact needs more than this to stop the UGV, so it is kept low enough that a
        wall always wins.
    """

    time_step: float = 0.005
    cmd_timeout: float = 0.5
    motor_accel: float = 20.0
    motor_angular_accel: float = 200.0  # [rad/s^2]


@dataclass(frozen=True, kw_only=True)
class CollisionEvent:
    """A UGV began touching an obstacle, a wall or another UGV."""

    time: float  # [s] sim time
    robot_id: str
    other: str  # 'obstacle <i>', 'wall' or 'robot <id>'
    point: tuple[float, float]  # [m]


@dataclass(frozen=True, kw_only=True)
class ShoveEvent:
    """A UGV pushed sideways by the world's script (or from outside).

    :param asked: the displacement asked for, to the robot's left [m] (negative: right).
    :param moved: the displacement applied [m]: less when the full one would overlap an
        obstacle, a wall or another robot (it stops short of touching).
    """

    time: float  # [s] sim time
    robot_id: str
    start: tuple[float, float]  # [m]
    end: tuple[float, float]  # [m]
    asked: float
    moved: float


@dataclass
class _Robot:
    spec: RobotSpec
    body: pymunk.Body
    control: pymunk.Body
    command: tuple[float, float] = (0.0, 0.0)
    command_time: float = -math.inf
    wheels: list[float] = field(default_factory=lambda: [0.0, 0.0])  # right, left [rad/s]


class Simulation:
    """The iSpace floor: step it, command the UGVs, read their poses."""

    def __init__(self, world: World, config: SimConfig | None = None) -> None:
        self.world = world
        self.config = config or SimConfig()
        self.time = 0.0  # [s]
        self.steps = 0
        self.events: list[CollisionEvent] = []
        self.shoves: list[ShoveEvent] = []
        # the world's shoves yet to happen, by robot
        self._scripted = {r.id: list(r.shoves) for r in world.robots if r.shoves}
        self.collision_count = 0
        self.space = pymunk.Space()
        self.space.gravity = (0.0, 0.0)
        self._shape_names: dict[pymunk.Shape, str] = {}
        self._add_static(world)
        self.robots: dict[str, _Robot] = {r.id: self._add_robot(r) for r in world.robots}
        self.space.on_collision(_ROBOT_TYPE, _OBSTACLE_TYPE, begin=self._on_begin)
        self.space.on_collision(_ROBOT_TYPE, _WALL_TYPE, begin=self._on_begin)
        self.space.on_collision(_ROBOT_TYPE, _ROBOT_TYPE, begin=self._on_begin)

    def _add_static(self, world: World) -> None:
        static = self.space.static_body
        for i, ob in enumerate(world.obstacles):
            shape: pymunk.Shape
            if ob.kind == 'circle':
                shape = pymunk.Circle(static, ob.radius, ob.center)
            else:
                shape = pymunk.Poly(static, [tuple(p) for p in ob.vertices])
            shape.collision_type = _OBSTACLE_TYPE
            shape.friction = 0.5
            self._shape_names[shape] = f'obstacle {i}'
            self.space.add(shape)
        w, h, t = world.width, world.height, _WALL_THICKNESS
        for a, b in (((0, 0), (w, 0)), ((w, 0), (w, h)), ((w, h), (0, h)), ((0, h), (0, 0))):
            # Segments offset outwards by their radius: the walls' faces are the floor's edges.
            ax, ay = a
            bx, by = b
            nx, ny = (by - ay), -(bx - ax)
            norm = math.hypot(nx, ny)
            off = (nx / norm * t, ny / norm * t)
            seg = pymunk.Segment(static, (ax + off[0], ay + off[1]), (bx + off[0], by + off[1]), t)
            seg.collision_type = _WALL_TYPE
            seg.friction = 0.5
            self._shape_names[seg] = 'wall'
            self.space.add(seg)

    def _add_robot(self, spec: RobotSpec) -> _Robot:
        moment = pymunk.moment_for_circle(spec.mass, 0, spec.body_radius)
        body = pymunk.Body(spec.mass, moment)
        body.position = spec.start[:2]
        body.angle = spec.start[2]
        shape = pymunk.Circle(body, spec.body_radius)
        shape.collision_type = _ROBOT_TYPE
        shape.friction = 0.5
        control = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
        control.position = body.position
        control.angle = body.angle
        pivot = pymunk.PivotJoint(control, body, (0, 0), (0, 0))
        pivot.max_bias = 0.0  # velocity matching only: no positional pull-back after a contact
        pivot.max_force = spec.mass * self.config.motor_accel
        gear = pymunk.GearJoint(control, body, 0.0, 1.0)
        gear.max_bias = 0.0
        gear.max_force = moment * self.config.motor_angular_accel
        self.space.add(body, shape, control, pivot, gear)
        self._shape_names[shape] = f'robot {spec.id}'
        return _Robot(spec, body, control)

    def _on_begin(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data: object) -> None:
        a, b = arbiter.shapes
        names = [self._shape_names.get(a, '?'), self._shape_names.get(b, '?')]
        points = arbiter.contact_point_set.points
        if points:
            p = points[0].point_a
        else:
            assert a.body is not None  # a shape in contact is attached to a body
            p = a.body.position
        for me, other in ((names[0], names[1]), (names[1], names[0])):
            if me.startswith('robot '):
                self.events.append(CollisionEvent(time=self.time, robot_id=me[6:], other=other,
                                                  point=(p.x, p.y)))
                self.collision_count += 1

    def set_command(self, robot_id: str, *, v: float, omega: float) -> None:
        """Command a UGV with linear speed ``v`` [m/s] and turn rate ``omega`` [rad/s]."""
        if not (math.isfinite(v) and math.isfinite(omega)):
            raise ValueError(f'non-finite command ({v}, {omega}) for {robot_id}')
        robot = self.robots[robot_id]
        robot.command = (float(v), float(omega))
        robot.command_time = self.time

    def shove(self, robot_id: str, left: float) -> ShoveEvent:
        """Displace a UGV by ``left`` metres to its left (negative: right), heading kept.

        The UGV slides that way, in steps of ``SHOVE_STEP``, until the next step would
        overlap an obstacle, a wall or another robot or leave the floor, and is set down
        where it last fitted (to 1 mm); its wheels keep turning, as a robot pushed by hand
        would. Nothing is jumped over.
        """
        if not math.isfinite(left):
            raise ValueError(f'non-finite shove {left} for {robot_id}')
        robot = self.robots[robot_id]
        body = robot.body
        shape = next(iter(body.shapes))
        x0, y0 = body.position
        nx, ny = -math.sin(body.angle), math.cos(body.angle)
        r, w, h = robot.spec.body_radius, self.world.width, self.world.height

        def fits(d: float) -> bool:
            x, y = x0 + nx * d, y0 + ny * d
            if not (r <= x <= w - r and r <= y <= h - r):
                return False
            self._place(robot, x, y)
            return not any(hit.shape is not shape for hit in self.space.shape_query(shape))

        sign, lo = math.copysign(1.0, left), 0.0
        while abs(lo) < abs(left):
            hi = sign * min(abs(lo) + SHOVE_STEP, abs(left))
            if fits(hi):
                lo = hi
                continue
            while abs(hi - lo) > 1e-3:  # the last fit is lo, the first overlap hi
                mid = 0.5 * (lo + hi)
                lo, hi = (mid, hi) if fits(mid) else (lo, mid)
            break
        self._place(robot, x0 + nx * lo, y0 + ny * lo)
        event = ShoveEvent(time=self.time, robot_id=robot_id, start=(x0, y0),
                           end=(x0 + nx * lo, y0 + ny * lo), asked=float(left), moved=lo)
        self.shoves.append(event)
        return event

    def _place(self, robot: _Robot, x: float, y: float) -> None:
        robot.body.position = robot.control.position = (x, y)
        self.space.reindex_shapes_for_body(robot.body)

    def step(self, n: int = 1) -> None:
        """Advance ``n`` physics steps."""
        dt = self.config.time_step
        for _ in range(n):
            for robot in self.robots.values():
                self._drive(robot, dt)
            self.space.step(dt)
            self.steps += 1
            self.time = self.steps * dt
            if self._scripted:
                self._scripted_shoves()

    def _scripted_shoves(self) -> None:
        """The world's shoves whose place a robot has just reached (each happens once)."""
        for rid, pending in self._scripted.items():
            x, y = self.robots[rid].body.position
            for shove in [s for s in pending if math.dist((x, y), s.at) <= SHOVE_REACH]:
                pending.remove(shove)
                self.shove(rid, shove.left)
        self._scripted = {rid: p for rid, p in self._scripted.items() if p}

    def _drive(self, robot: _Robot, dt: float) -> None:
        spec = robot.spec
        if self.time - robot.command_time > self.config.cmd_timeout:
            target = (0.0, 0.0)  # watchdog: the paper's safe state when the link is cut
        else:
            target = wheel_speeds(*robot.command, wheel_radius=spec.wheel_radius,
                                  track_width=spec.track_width)
            target = clip_wheel_speeds(*target, spec.max_wheel_speed)
        step = spec.max_wheel_accel * dt
        for i in (0, 1):
            robot.wheels[i] += float(np.clip(target[i] - robot.wheels[i], -step, step))
        v, omega = body_velocity(*robot.wheels, wheel_radius=spec.wheel_radius,
                                 track_width=spec.track_width)
        # Mid-step heading: second-order accurate arcs at a 5 ms step.
        heading = robot.body.angle + 0.5 * omega * dt
        robot.control.velocity = (v * math.cos(heading), v * math.sin(heading))
        robot.control.angular_velocity = omega

    def pose(self, robot_id: str) -> tuple[float, float, float]:
        """(x [m], y [m], theta [rad], wrapped to [-pi, pi)) of a UGV's centre."""
        body = self.robots[robot_id].body
        return body.position.x, body.position.y, float(wrap_angle(body.angle))

    def twist(self, robot_id: str) -> tuple[float, float, float]:
        """(v_forward [m/s], v_lateral [m/s], omega [rad/s]) of a UGV in its body frame."""
        body = self.robots[robot_id].body
        c, s = math.cos(body.angle), math.sin(body.angle)
        vx, vy = body.velocity
        return c * vx + s * vy, -s * vx + c * vy, body.angular_velocity

    def wheel_speeds_of(self, robot_id: str) -> tuple[float, float]:
        """(omega_R, omega_L) [rad/s] the drive is turning at."""
        right, left = self.robots[robot_id].wheels
        return right, left

    def poses(self) -> dict[str, tuple[float, float, float]]:
        """Every UGV's pose."""
        return {rid: self.pose(rid) for rid in self.robots}
