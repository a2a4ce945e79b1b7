"""What the two ends of a deployment must agree on, and where they differ (no ROS).

``ispace site`` and ``ispace nc`` each build every node's parameters from their own options;
the links' settings (after ``--params``), the NC preset and how commands are played out
decide nodes on both hosts (the NC's relays and timeouts, the robot's playout buffer), so
the two must be the same. Each end sends its :func:`link_settings` to the other
(:data:`SETTINGS_TOPICS`), and refuses to run with a far end whose settings differ.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from typing import Any

# Latched std_msgs/String topics of each UGV: one end's settings, JSON, for the other.
SETTINGS_TOPICS = {'site': '/{robot}/link_settings/site', 'nc': '/{robot}/link_settings/nc'}
SETTINGS_TYPE = 'std_msgs/msg/String'
_TOLERANCE = 1e-9  # [s] or share: the same float read back from text


def link_settings(robot: str, *, links: Sequence[float], playout: float,
                  nc: str, stamped: bool, transport: str, camera_rate: float,
                  compensation: str | None, edge_at_site: bool = False) -> dict[str, Any]:
    """One UGV's settings both ends must share.

    :param links: uplink delay, jitter, loss, downlink delay, jitter, loss.
    :param playout: the robot's command latency [s].
    :param edge_at_site: perception at the site (the uplink carries edge maps and poses).
    """
    return {'robot': robot, 'links': [float(v) for v in links], 'playout': float(playout),
            'nc': nc, 'stamped': bool(stamped), 'transport': transport,
            'camera_rate': float(camera_rate), 'compensation': compensation,
            'edge_at_site': bool(edge_at_site)}


def encode(settings: Mapping[str, Any]) -> str:
    """The JSON text of ``settings`` (sorted keys)."""
    return json.dumps(settings, sort_keys=True)


_NAMES = {'links': ('--uplink-delay', '--jitter', '--loss', '--downlink-delay', '--jitter',
                    '--loss'),
          'playout': '--command-latency (or the delays)', 'nc': '--nc',
          'stamped': 'the commands (stamped or not: --nc)', 'transport': '--transport',
          'camera_rate': '--camera-rate', 'compensation': '--compensation',
          'edge_at_site': '--edge-at-site'}


def differences(own: Mapping[str, Any], far_text: str) -> list[str]:
    """What differs between this end's settings and the far end's (JSON text); [] if none.

    A far text that is not such settings is one difference, described.
    """
    try:
        far = json.loads(far_text)
        if not isinstance(far, dict) or set(far) != set(own):
            raise ValueError('other fields')
    except ValueError as exc:
        return [f'the far end sent no settings this end understands ({exc})']
    out = []
    for key, mine in own.items():
        theirs = far[key]
        if key == 'links':
            if not isinstance(theirs, list) or len(theirs) != len(mine):
                out.append(f'links: {theirs!r}')
                continue
            names = _NAMES['links']
            for i, (a, b) in enumerate(zip(mine, theirs, strict=True)):
                link = 'uplink' if i < 3 else 'downlink'
                if not _same(a, b):
                    out.append(f'{link} {names[i].lstrip("-")}: here {a}, there {b}')
        elif not _same(mine, theirs):
            out.append(f'{key} ({_NAMES.get(key, key)}): here {mine}, there {theirs}')
    return out


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, float) and isinstance(b, (int, float)) and not isinstance(b, bool):
        return math.isclose(a, float(b), rel_tol=0.0, abs_tol=_TOLERANCE)
    return bool(a == b)
