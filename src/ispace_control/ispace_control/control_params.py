"""The parameters of the ``control`` node, declared once (names, defaults, ranges, meaning)."""

from __future__ import annotations

from ispace_common.other_robots import TRAFFIC_SCHEMES
from ispace_common.params import AUTOSTART, Param

from ispace_control.controller import COMPENSATIONS
from ispace_control.plan_input import MODES
from ispace_control.qcfpt import LOOKAHEAD_RULES
from ispace_control.safety_filter import SafetyConfig

_S = SafetyConfig()

PARAMS = (
    Param('dmax', 0.3, 'maximum look-ahead distance d_max [m] (eq. 11a)', low=0.02, high=5.0),
    Param('beta', 0.5, 'look-ahead shrink rate with abs(A) [m] (eq. 11a)', low=0.0, high=100.0),
    Param('alpha', 0.3, 'tracker speed gain alpha [m/s] (eq. 11b)', low=0.01, high=2.0),
    Param(
        'min_lookahead', 0.0,
        'floor of the look-ahead d0 [m] (a few pose errors: a one-cell reference can lock '
        "the tracker into a turn in place); 0: one cell, the paper's", low=0.0, high=1.0,
    ),
    Param('lookahead_rule', 'previous', "d0 from the previous step's abs(A), or probe: the "
          "paper's eq. (11a), A of a one-cell probe, floor(abs(A))", choices=LOOKAHEAD_RULES),
    Param('fixed_lookahead_steps', 0, 'hold delta_L at this many cells [cells] (the '
          "paper's fixed look-ahead runs); 0: dynamic, by lookahead_rule", low=0, high=100),
    Param('max_linear_speed', 0.45, 'limit on |v| [m/s]', low=0.01, high=5.0),
    Param('max_angular_speed', 3.0, 'limit on |omega| [rad/s]', low=0.05, high=20.0),
    Param('wheel_radius', 0.03, 'wheel radius r [m] (eq. 1)', low=0.001, high=1.0),
    Param('track_width', 0.2, 'track width W [m] (eq. 1)', low=0.01, high=5.0),
    Param(
        'max_wheel_speed', 15.0, 'wheel speed limit [rad/s] through eq. (1); 0 disables it',
        low=0.0, high=1000.0,
    ),
    Param(
        'max_wheel_accel', 0.0,
        "the robot's wheel acceleration limit [rad/s^2], which the predictor models; 0: a "
        'command acts at once', low=0.0, high=1e5,
    ),
    Param(
        'cmd_timeout', 0.0,
        "the robot's watchdog [s]: it brakes this long after its last command when no other "
        'comes (lost frames or commands); the predictor models it; 0: none', low=0.0,
        high=3600.0,
    ),
    Param('goal_tolerance', 0.05, 'stop within this distance of the goal [m]', low=0.0, high=2.0),
    Param(
        'pose_timeout', 1.5,
        'a pose older than this [s] (now - capture stamp) gives a stop, and so does a newest '
        'pose this old when no other comes (the watchdog sends zero commands)',
        low=0.01, high=60.0,
    ),
    Param(
        'field_timeout', 1.5,
        'a guidance field whose source edge map was captured longer ago than this [s] '
        '(guidance_field/info map_load_time) gives a stop; 0: track the last field however '
        'old. A zero map_load_time is never stale',
        low=0.0, high=3600.0,
    ),
    Param('mode', 'goal_seeking', 'goal_seeking: the tracker on guidance_field; path_tracking: '
          'along the stored path of plan (the baseline NC)', choices=MODES, read_only=True),
    Param(
        'compensation', 'predictor', 'delay compensation (predictor measures best: README)',
        choices=COMPENSATIONS,
    ),
    Param(
        'downlink_delay', 0.0, 'expected delay from sending a command to its effect [s]',
        low=0.0, high=10.0,
    ),
    Param(
        'use_stamped_cmd_vel', False,
        'publish TwistStamped (stamp = pose capture stamp) instead of Twist', read_only=True,
    ),
    Param('gsm_table', '', 'GSM gain table YAML (empty: the packaged table)', read_only=True),
    Param(
        'command_copies', 1,
        'send each TwistStamped this many times (a lossy downlink then loses a command only '
        'when it loses every copy; the robot keeps one per stamp)', low=1, high=10,
    ),
    Param(
        'command_latency', 0.0,
        'the robot applies each command at its pose capture stamp + this [s] (a playout '
        'buffer; needs use_stamped_cmd_vel); 0: on arrival, downlink_delay after sending. '
        "May change while running (a console's new link delay), as the robot's own does",
        low=0.0, high=10.0,
    ),
    Param(
        'hold', False,
        "the operator's stop: while true every pose gives a zero command (the predictor "
        'knows the robot stands); false: track again',
    ),
    Param('traffic', 'rules', 'filter: the safety filter (barrier functions on other_robots) '
          "changes each command as little as keeps the robots apart; rules, none: the planner's "
          'field alone keeps them apart (or nothing does)', choices=TRAFFIC_SCHEMES,
          read_only=True),
    Param('body_radius', _S.body_radius, "this UGV's body radius [m] (the safety filter)",
          low=0.01, high=2.0),
    Param('safety_margin', _S.margin, 'the safety filter keeps two bodies this far apart '
          'beyond their radii [m]', low=0.0, high=1.0),
    Param('safety_gamma', _S.gamma, "the safety filter's barrier rate [1/s]: how fast a robot "
          'may close in on another (h decays at most as exp(-gamma t))', low=0.01, high=20.0),
    Param('safety_offset', _S.offset, 'the point the safety filter steers, this far ahead of '
          'the centre [m]', low=0.005, high=0.5),
    Param('safety_range', _S.sensing_range, 'other robots farther than this are left out of '
          'the safety filter [m]', low=0.05, high=100.0),
    Param('keep_right', _S.keep_right, 'the safety filter adds a sideways speed to the right '
          'of each near robot, this fraction of the nominal speed at safety_margin (a pair '
          'passes on the right, a group circulates) [-]; 0: none', low=0.0, high=5.0),
    Param('keep_right_range', _S.keep_right_range, 'the sideways part starts when two bodies '
          'are this close, rim to rim beyond safety_margin [m]', low=0.0, high=5.0),
    AUTOSTART,
)
