"""The frame names of the system, stated once (no ROS).

``map``: the workspace's floor, metres, x right, y up, origin at its bottom-left corner
(what every pose, grid, field and goal is in). ``<id>/base_link``: a robot's body (the
simulator's odometry child frame, the commands' frame). ``overhead_camera``: the camera's
images.
"""

from __future__ import annotations

MAP_FRAME = 'map'
CAMERA_FRAME = 'overhead_camera'


def base_link(robot: str) -> str:
    """The body frame of robot ``robot`` (``ugv0/base_link``; ``base_link`` for '')."""
    return f'{robot}/base_link' if robot else 'base_link'


def robot_of(namespace: str) -> str:
    """The robot a node's namespace names: its last part (``/ugv0`` -> ``ugv0``; ``/`` -> '')."""
    return namespace.rstrip('/').rsplit('/', 1)[-1]
