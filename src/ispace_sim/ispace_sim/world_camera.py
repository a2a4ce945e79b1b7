"""A world's one camera (its ``camera:`` section) and what its tags need of it (no ROS).

The section gives the lens and pose (``ispace_common.camera_model.CameraModel``) and the
sensor; the camera must see the whole workspace. A world of tagged robots needs each tag's
modules to get at least ``MIN_PX_PER_MODULE`` pixels anywhere in the workspace.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from ispace_common.camera_array import CameraArray
from ispace_common.camera_model import CameraModel
from ispace_common.markers import MIN_PX_PER_MODULE, TAG_SIDE, tag_modules

from ispace_sim.world_fields import Fields, WorldError, as_number, short

if TYPE_CHECKING:
    from ispace_sim.world import RobotSpec


@dataclass(frozen=True, kw_only=True)
class CameraSpec:
    """A world's one camera (its ``camera:`` key): the lens and pose, and the sensor.

    :param noise: sensor noise, Gaussian std [8-bit levels].
    :param blur_px: optical blur, Gaussian sigma [px].
    :param vignetting: brightness lost in the image corners (0-1, a cos^4-like falloff).
    :param exposure_flicker: std of a per-frame gain around 1 (e.g. 0.05).
    """

    model: CameraModel
    rate_hz: float = 5.0
    noise: float = 0.0
    blur_px: float = 0.0
    vignetting: float = 0.0
    exposure_flicker: float = 0.0


IDEAL_CAMERA_WIDTH_PX = 320  # the ideal top-down camera of a world without camera:


def check_tag_pixels(kind: str, robots: tuple[RobotSpec, ...], camera: CameraSpec | None,
                      width: float, height: float, *,
                      cameras: CameraArray | None = None) -> None:
    """Refuse tags that the camera sees with fewer than ``MIN_PX_PER_MODULE`` a module.

    The pixels a metre are the fewest over the workspace's corners at each robot's marker
    height (the farthest places from a tilted camera); of an array of ideal views, its
    coarsest view's.
    """
    for r in robots:
        modules = tag_modules(kind) + 2  # the tag and its one-module white margin
        module = TAG_SIDE * 2 * r.body_radius / modules  # [m]
        if cameras is not None:
            view = cameras.views[0]
            px_per_m = 1.0 / max(v.resolution() for v in cameras.views)
            where = (f'the camera array ({len(cameras.views)} views of {view.width_px} x '
                     f'{view.height_px} px)')
        elif camera is None:
            px_per_m, where = IDEAL_CAMERA_WIDTH_PX / width, (
                f'the ideal {IDEAL_CAMERA_WIDTH_PX} px wide top-down camera')
        else:
            m = camera.model
            corners = np.array([[0.0, 0.0], [width, 0.0], [width, height], [0.0, height]])
            px_per_m = math.inf
            for x, y in corners:
                uv = m.project([[x, y, r.marker_height], [x + 0.01, y, r.marker_height],
                                [x, y + 0.01, r.marker_height]])
                px_per_m = min(px_per_m, float(np.linalg.norm(uv[1] - uv[0])) / 0.01,
                               float(np.linalg.norm(uv[2] - uv[0])) / 0.01)
            where = f'the camera ({m.width_px} x {m.height_px} px) at the workspace corners'
        px = module * px_per_m
        if px < MIN_PX_PER_MODULE:
            side = TAG_SIDE * 2 * r.body_radius
            raise WorldError(f'markers: the {kind} plate of {r.id} ({side:.3f} m, {modules} '
                             f'modules with its margin) gets {px:.1f} px a module from '
                             f'{where}; it needs {MIN_PX_PER_MODULE:g}: give the world a larger '
                             'camera (camera: width_px, height_px; cameras: more views) or '
                             'bigger robots')


def parse_camera(f: Fields, width: float, height: float) -> CameraSpec:
    """The ``camera:`` section: a pinhole with distortion that sees the whole workspace."""
    size = [f.get(k, int, d) for k, d in (('width_px', 320), ('height_px', 240))]
    for key, n in zip(('width_px', 'height_px'), size, strict=True):
        if not 16 <= n <= 4096:
            raise WorldError(f'{f.where}.{key}: {n} is not in [16, 4096] px')
    position = f.get('position', list)
    if len(position) != 3:
        raise WorldError(f'{f.where}.position: expected [x, y, z], got {short(position)}')
    px, py, pz = (as_number(v, f'{f.where}.position') for v in position)
    if not 0.3 <= pz <= 50.0:
        raise WorldError(f'{f.where}.position: z {pz} m is not in [0.3, 50] (above the '
                         'floor, over the obstacles)')
    look = f.point('look_at')
    fov = f.number('fov_deg', low=5.0, high=170.0)
    dist = f.get('distortion', list, [0.0] * 5)
    if len(dist) != 5:
        raise WorldError(f'{f.where}.distortion: expected [k1, k2, p1, p2, k3], got '
                         f'{short(dist)}')
    coeffs = tuple(as_number(v, f'{f.where}.distortion') for v in dist)
    if max(abs(c) for c in coeffs) > 10.0:
        raise WorldError(f'{f.where}.distortion: coefficients beyond +-10 are not a lens')
    try:
        model = CameraModel(width_px=size[0], height_px=size[1], position=(px, py, pz),
                            look_at=look, fov_deg=fov, distortion=coeffs)  # type: ignore[arg-type]
        _ = model.rotation
    except ValueError as exc:
        raise WorldError(f'{f.where}: {exc}') from None
    spec = CameraSpec(model=model, rate_hz=f.number('rate_hz', low=0.1, high=240.0, default=5.0),
                      noise=f.number('noise', low=0.0, high=128.0, default=0.0),
                      blur_px=f.number('blur_px', low=0.0, high=20.0, default=0.0),
                      vignetting=f.number('vignetting', low=0.0, high=1.0, default=0.0),
                      exposure_flicker=f.number('exposure_flicker', low=0.0, high=0.5,
                                                default=0.0))
    f.reject_unknown()
    corners = np.array([[0.0, 0.0, 0.0], [width, 0.0, 0.0], [width, height, 0.0],
                        [0.0, height, 0.0]])
    in_front = model.depth(corners) > 0
    uv = model.project(corners)
    inside = in_front & (uv[:, 0] >= -0.5) & (uv[:, 0] <= size[0] - 0.5) & (
        uv[:, 1] >= -0.5) & (uv[:, 1] <= size[1] - 0.5)
    if not inside.all():
        k = int(np.argmin(inside))
        raise WorldError(f'{f.where}: the workspace corner ({corners[k, 0]:g}, '
                         f'{corners[k, 1]:g}) is outside the image: widen fov_deg, raise '
                         'the camera or move look_at')
    return spec
