"""The network controllers a run can use (``ispace run --nc``), as node parameters.

An NC is a preset: the parameters it gives the NC nodes (perception, planner, control) and
whether its commands are stamped (TwistStamped with the robot's playout buffer and copies
on a lossy downlink) or plain Twists applied on arrival. A parameter file (``--params``)
may change each of these parameters afterwards, node by node, so any mix of the parts can
be run (template matching with the harmonic field, say).

- ``ispace``: this project's NC: the LoG on every colour channel, the harmonic field on the
  configuration space, the tracker with the previous step's |A|, the predictor, the
  playout buffer and command copies.
- ``paper``: the NC as the paper writes it (Secs. III, IV): the paper's LoG (on each colour
  channel, not on the grey image alone: see the preset), the exact harmonic field of
  eq. (7), eq. (11a) with the floor of |A| and A from a one-cell probe in the same step,
  the paper's tracker parameters, GSM its only delay compensation, plain Twists applied
  on arrival.
- ``baseline``: the paper's Sec. V comparison: template matching for the obstacles and the
  UGV, obstacles as discs of r_safe, a fast marching path planned once per goal before the
  UGV moves (Sec. V.D(3)), path tracking along it; otherwise as ``paper``.
- ``baseline-replan``: ``baseline`` with the path planned again from the robot's newest
  pose on every changed map (a goal seeker with a fast marching planner: stronger than the
  paper's baseline, and not what its Figs. 17, 22 and 23 test).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any


@dataclass(frozen=True)
class NcProfile:
    """One NC: its parameters by node name (``perception``, ``planner``, ``control``).

    :param stamped_commands: TwistStamped commands (the playout buffer, copies on a lossy
        downlink); False: plain Twists the robot applies on arrival.
    """

    name: str
    text: str
    stamped_commands: bool
    params: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)


# The paper's tracker (Sec. IV): eq. (11a) as printed with A from the one-cell probe and
# beta = 1 (its text), no floor on d0, GSM its delay compensation; d_max and alpha of the
# iSpace robots' first parameter set (0.775 m, 0.36 m/s). A one-cell probe's |A| is about
# 80 / m per radian of heading error, so floor(|A|) >= 1 from 0.7 degrees on and d0 falls to
# dmax / (1 + 80 theta): the first set's d_max keeps 4 cells or more up to 10 degrees, the
# second set's 0.2 m only up to 2.5 (with it the robot weaves in place at 0.3 s of delay and
# does not arrive within 60 s; README of ispace_control).
_PAPER_CONTROL: Mapping[str, Any] = {
    'dmax': 0.775, 'beta': 1.0, 'alpha': 0.36, 'min_lookahead': 0.0,
    'lookahead_rule': 'probe', 'compensation': 'gsm',
}

# The baseline's tracker: d_max of the iSpace robots' second set (the curve to a reference d0
# along a bending path cuts its corners by about d0^2 / (8 R), more than r_safe leaves at
# 0.775 m: collisions on default).
_BASELINE_CONTROL: Mapping[str, Any] = {**_PAPER_CONTROL, 'mode': 'path_tracking', 'dmax': 0.2}


def _baseline(name: str, text: str, *, replan: str) -> NcProfile:
    """A baseline NC: templates, a fast marching path (planned per ``fm_replan``), tracking."""
    return NcProfile(name, text, stamped_commands=False,
                     params={'perception': {'detector': 'templates'},
                             'planner': {'method': 'fm', 'fm_replan': replan},
                             'control': dict(_BASELINE_CONTROL)})


NC_PROFILES: Mapping[str, NcProfile] = {
    'ispace': NcProfile(
        'ispace', "this project's NC: colour LoG, configuration-space field, predictor, "
        'playout buffer', stamped_commands=True),
    'paper': NcProfile(
        'paper', "the paper's NC: LoG, exact eq. (7), eq. (11a) as printed, GSM, "
        'plain Twists', stamped_commands=False,
        # The paper's detector runs on the grey image; on each colour channel here (the same
        # LoG, an edge where any channel has one): cluttered's yellow disc has the floor's
        # luminance, so the grey LoG draws no edge on it and every run touches it.
        # channels: gray in a parameter file gives the literal detector.
        params={'perception': {'channels': 'max'}, 'planner': {'method': 'mg'},
                'control': dict(_PAPER_CONTROL)}),
    'baseline': _baseline(
        'baseline', "the paper's Sec. V baseline: template matching, a fast marching path "
        'planned once per goal, path tracking, GSM, plain Twists', replan='goal'),
    'baseline-replan': _baseline(
        'baseline-replan', 'the baseline with its fast marching path planned again on every '
        'changed map, from the newest pose', replan='map'),
}
NC_NAMES = tuple(NC_PROFILES)


def nc_profile(name: str) -> NcProfile:
    """The profile of an NC name.

    :raises ValueError: an unknown name (the message lists the known ones).
    """
    try:
        return NC_PROFILES[name]
    except KeyError:
        raise ValueError(f'--nc {name!r}: not one of {", ".join(NC_NAMES)}') from None
