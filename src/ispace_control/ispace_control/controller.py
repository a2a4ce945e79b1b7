"""The controller loop body shared by the ROS node and the kinematic simulation (no ROS).

``Controller.step`` takes one camera pose with its capture time and returns the command
to send now, applying the delay compensation selected by ``compensation``:

- ``none``: the paper's tracker on the pose as measured;
- ``gsm``: the tracker's (v, omega) times beta(delay, |A|) from the gain table, with
  delay = (now - capture) + downlink_delay (Tipsuwan and Chow 2004);
- ``predictor``: the tracker on the pose predicted for now + downlink_delay from the
  commands already sent (``ispace_control.predictor``).

(The two together were measured in the whole loop: any gain below 1 on top of the predictor
made the time, the mean and the max error worse, so there is no such mode.)

Every command returned (including holds) is recorded for the predictor: as sent at
``now``, or with a playout buffer (``command_latency``) by the time it takes effect. With a
playout buffer, a frame older than one already answered gets the command already in effect
at its slot, so the newer commands' predictions stay exact.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from ispace_control.gsm import GainTable
from ispace_control.path_tracking import TrackPath, track_path
from ispace_control.predictor import (
    CommandHistory,
    Drive,
    predict_pose,
    predict_with_history,
)
from ispace_control.qcfpt import (
    MIN_FIELD_NORM,
    GuidanceField,
    TrackerConfig,
    TrackerOutput,
    clip_to_limits,
    track,
)
from ispace_control.safety_filter import (
    Clearance,
    Neighbour,
    SafetyConfig,
    filter_command,
    predict,
)

COMPENSATIONS = ('none', 'gsm', 'predictor')


@dataclass(frozen=True, kw_only=True)
class ControllerConfig:
    """The tracker plus the delay compensation.

    :param compensation: one of COMPENSATIONS.
    :param downlink_delay: expected delay [s] from sending a command to its effect.
    :param command_latency: when > 0, the robot applies each command at its pose's capture
        time + this [s] (a playout buffer that makes the loop delay constant); the
        predictor then knows exactly when every command acts, and ``downlink_delay`` is
        not used.
    :param max_wheel_accel: the robot's wheel acceleration limit [rad/s^2], which the
        predictor models (a command's speed is reached over a ramp); 0: at once.
    :param cmd_timeout: the robot's watchdog [s] (it brakes this long after the last
        command when no other comes: lost frames or commands), which the predictor models;
        0: none.
    :param safety: the safety filter among other robots (``ispace_control.safety_filter``);
        None: none.
    """

    tracker: TrackerConfig = field(default_factory=TrackerConfig)
    compensation: str = 'predictor'
    downlink_delay: float = 0.0
    command_latency: float = 0.0
    max_wheel_accel: float = 0.0
    cmd_timeout: float = 0.0
    safety: SafetyConfig | None = None

    def drive(self) -> Drive | None:
        """The drive the predictor models; None: commands act at once and hold."""
        if self.max_wheel_accel <= 0.0 and self.cmd_timeout <= 0.0:
            return None
        t = self.tracker
        return Drive(wheel_radius=t.wheel_radius, track_width=t.track_width,
                     max_wheel_accel=self.max_wheel_accel, max_wheel_speed=t.max_wheel_speed,
                     cmd_timeout=self.cmd_timeout)

    def __post_init__(self) -> None:
        if self.compensation not in COMPENSATIONS:
            raise ValueError(f'compensation {self.compensation!r} not in {COMPENSATIONS}')


@dataclass(frozen=True, kw_only=True)
class ControlStep:
    """What one step decided.

    :param v: command [m/s].
    :param omega: command [rad/s].
    :param gain: the GSM gain applied (1 without GSM).
    :param delay: pose age + expected downlink delay [s].
    :param pose_used: the (x, y, yaw) the tracker ran on (predicted or measured).
    :param tracker: the tracker's own output (reference point, A, d0, delta_L, status).
    """

    v: float
    omega: float
    gain: float
    delay: float
    pose_used: tuple[float, float, float]
    tracker: TrackerOutput


class Controller:
    """The stateful tracker: previous |A| for the look-ahead, sent commands for prediction."""

    def __init__(self, cfg: ControllerConfig, gain_table: GainTable | None = None) -> None:
        if cfg.compensation == 'gsm' and gain_table is None:
            raise ValueError(f'compensation {cfg.compensation!r} needs a gain table')
        self.cfg = cfg
        self.gain_table = gain_table
        self.history = CommandHistory()
        self.prev_abs_a: float | None = None
        self._drive = cfg.drive()
        self._clearance_of: tuple[GuidanceField, Clearance] | None = None

    def _clearance(self, guidance: GuidanceField | TrackPath) -> Clearance | None:
        """The static workspace's clearance of a guidance field (kept for the same field)."""
        if not isinstance(guidance, GuidanceField):
            return None
        if self._clearance_of is None or self._clearance_of[0] is not guidance:
            blocked = np.hypot(guidance.vx, guidance.vy) < MIN_FIELD_NORM
            self._clearance_of = (guidance, Clearance.of(
                blocked, resolution=guidance.resolution, origin=guidance.origin))
        return self._clearance_of[1]

    def reset(self) -> None:
        """Forget the look-ahead state and the command history (new goal or field)."""
        self.prev_abs_a = None
        self.history.clear()

    def _record(self, now: float, capture_time: float, v: float, omega: float) -> None:
        """Keep a sent command for the predictor, keyed by its send or its effect time."""
        if self.cfg.command_latency <= 0.0:
            self.history.add(now, v=v, omega=omega)
            return
        # The robot's playout buffer applies each command at its own time, in stamp order,
        # however the links reorder them.
        self.history.insert(capture_time + self.cfg.command_latency, v=v, omega=omega)

    def hold(self, now: float, capture_time: float | None = None) -> None:
        """Record that a zero command was sent at ``now`` [s] (a rejected input)."""
        self._record(now, now if capture_time is None else capture_time, 0.0, 0.0)

    def step(
        self,
        pose: tuple[float, float, float],
        capture_time: float,
        *,
        now: float,
        guidance: GuidanceField | TrackPath,
        goal: tuple[float, float] | None,
        others: Sequence[Neighbour] = (),
        others_stamp: float = 0.0,
    ) -> ControlStep:
        """The command to send at ``now`` [s] for ``pose`` captured at ``capture_time`` [s].

        :param others: the other robots the safety filter keeps clear of (with ``safety``),
            as sensed at ``others_stamp`` [s]; they are moved along their velocities to when
            the command acts.
        """
        cfg = self.cfg
        use = pose
        if cfg.command_latency > 0.0:
            delay = cfg.command_latency
            if cfg.compensation == 'predictor':
                # The history holds effect times: predict to this command's own.
                use = predict_pose(pose, t_from=capture_time,
                                   t_to=capture_time + cfg.command_latency,
                                   effects=self.history.effects(0.0), drive=self._drive)
        else:
            delay = max(0.0, now - capture_time) + cfg.downlink_delay
            if cfg.compensation == 'predictor':
                use = predict_with_history(
                    pose, capture_time=capture_time, now=now, history=self.history,
                    downlink_delay=cfg.downlink_delay, drive=self._drive,
                )
        if isinstance(guidance, TrackPath):  # path tracking on a stored path (the baseline)
            out = track_path(use, guidance, cfg=cfg.tracker, goal=goal,
                             prev_abs_a=self.prev_abs_a)
        else:
            out = track(use, guidance, cfg=cfg.tracker, goal=goal, prev_abs_a=self.prev_abs_a)
        t_effect = capture_time + cfg.command_latency
        if cfg.command_latency > 0.0 and len(self.history) and (
                self.history.last_time() > t_effect):
            # A frame older than one already answered (a reordering uplink): the newer
            # commands were predicted with the command then in effect holding through this
            # frame's slot, so it is sent again (it also keeps the robot's watchdog fed).
            v, omega = self.history.active(t_effect)
            self._record(now, capture_time, v, omega)
            return ControlStep(v=v, omega=omega, gain=1.0, delay=cfg.command_latency,
                               pose_used=use, tracker=out)
        gain = 1.0
        if out.status == 'track':
            self.prev_abs_a = abs(out.a)
            if self.gain_table is not None and cfg.compensation == 'gsm':
                gain = self.gain_table(delay, abs(out.a))
        else:
            self.prev_abs_a = None
        # a gain above 1 must not lift the command over the robot's limits
        v, omega = clip_to_limits(out.v * gain, out.omega * gain, cfg=cfg.tracker)
        if cfg.safety is not None and others:
            effect = t_effect if cfg.command_latency > 0.0 else now + cfg.downlink_delay
            f = filter_command(use, v, omega, predict(others, effect - others_stamp),
                               cfg=cfg.safety, clearance=self._clearance(guidance))
            if f.active:  # scaled back into the limits, the barriers still hold (0 does)
                v, omega = clip_to_limits(f.v, f.omega, cfg=cfg.tracker)
        self._record(now, capture_time, v, omega)
        return ControlStep(v=v, omega=omega, gain=gain, delay=delay, pose_used=use, tracker=out)
