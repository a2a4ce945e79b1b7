"""The controller loop body shared by the ROS node and the kinematic simulation (no ROS).

``Controller.step`` takes one camera pose with its capture time and returns the command
to send now, applying the delay compensation selected by ``compensation``:

- ``none``: the paper's tracker on the pose as measured;
- ``gsm``: the tracker's (v, omega) times beta(delay, |A|) from the gain table, with
  delay = (now - capture) + downlink_delay (Tipsuwan and Chow 2004);
- ``predictor``: the tracker on the pose predicted for now + downlink_delay from the
  commands already sent (``ispace_control.predictor``);
- ``gsm+predictor``: both, with the table tuned for the predictor in the loop.

Every command returned (including holds) is recorded as sent at ``now`` for the predictor.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from ispace_control.gsm import GainTable
from ispace_control.predictor import CommandHistory, predict_with_history
from ispace_control.qcfpt import GuidanceField, TrackerConfig, TrackerOutput, track

COMPENSATIONS = ('none', 'gsm', 'predictor', 'gsm+predictor')


@dataclass(frozen=True)
class ControllerConfig:
    """The tracker plus the delay compensation.

    :param compensation: one of COMPENSATIONS.
    :param downlink_delay: expected delay [s] from sending a command to its effect.
    """

    tracker: TrackerConfig = field(default_factory=TrackerConfig)
    compensation: str = 'predictor'
    downlink_delay: float = 0.0

    def __post_init__(self) -> None:
        if self.compensation not in COMPENSATIONS:
            raise ValueError(f'compensation {self.compensation!r} not in {COMPENSATIONS}')


@dataclass(frozen=True)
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
        if cfg.compensation in ('gsm', 'gsm+predictor') and gain_table is None:
            raise ValueError(f'compensation {cfg.compensation!r} needs a gain table')
        self.cfg = cfg
        self.gain_table = gain_table
        self.history = CommandHistory()
        self.prev_abs_a: float | None = None

    def reset(self) -> None:
        """Forget the look-ahead state and the command history (new goal or field)."""
        self.prev_abs_a = None
        self.history.clear()

    def hold(self, now: float) -> None:
        """Record that a zero command was sent at ``now`` [s] (a rejected input)."""
        self.history.add(now, 0.0, 0.0)

    def step(
        self,
        pose: tuple[float, float, float],
        capture_time: float,
        now: float,
        guidance: GuidanceField,
        goal: tuple[float, float] | None,
    ) -> ControlStep:
        """The command to send at ``now`` [s] for ``pose`` captured at ``capture_time`` [s]."""
        cfg = self.cfg
        delay = max(0.0, now - capture_time) + cfg.downlink_delay
        use = pose
        if cfg.compensation in ('predictor', 'gsm+predictor'):
            use = predict_with_history(
                pose, capture_time, now, self.history, cfg.downlink_delay
            )
        out = track(use[0], use[1], use[2], guidance, cfg.tracker, goal, self.prev_abs_a)
        gain = 1.0
        if out.status == 'track':
            self.prev_abs_a = abs(out.a)
            if self.gain_table is not None and cfg.compensation in ('gsm', 'gsm+predictor'):
                gain = self.gain_table(delay, abs(out.a))
        else:
            self.prev_abs_a = None
        v, omega = out.v * gain, out.omega * gain
        self.history.add(now, v, omega)
        return ControlStep(v, omega, gain, delay, use, out)
