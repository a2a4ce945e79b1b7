"""Camera arrays: overhead views of one workspace, each with its ground-plane homography.

No ROS imports. A view's homography H maps a map point (x, y) [m] (frame ``map``: origin at
the workspace's bottom-left corner, x right, y up) to its image pixel (u right, v down, a
pixel's coordinates are those of its centre): [u, v, 1] ~ H [x, y, 1]. The views of an array
travel as one image, tiled row-major: view ``i`` is the tile at row ``i // columns`` and
column ``i % columns``, every tile of the views' common size. A calibration file is YAML
(docs/worlds.md, "Camera array"); ``load_calibration`` validates every field and raises
``CalibrationError`` naming the first bad one.

A view is either a homography alone (an ideal pinhole looking straight down: its pixels are
undistorted) or a camera's calibration (``ispace_common.calibration``: lens, pose, the
marker plane) with a name; then ``homography`` is its floor homography, to *undistorted*
pixels. An array's views are all of one kind.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, cast

import numpy as np
import yaml
from numpy.typing import ArrayLike, NDArray

from ispace_common.calibration import (
    Calibration,
    CalibrationFileError,
    calibration_document,
    parse_calibration,
)

# A marker is whole, with the detector's window (1.5 R) and a 0.5 R weight ramp, in at least
# one view anywhere in an overlap band of 4 R + 2 cm (R = 0.12 m, the default body radius).
DEFAULT_OVERLAP = 0.5  # [m]
MIN_SIDE, MAX_SIDE = 16, 4096  # [px] of a view, and of the tiled image

Matrix3 = tuple[tuple[float, float, float], tuple[float, float, float],
                tuple[float, float, float]]


class CalibrationError(ValueError):
    """A camera array description that cannot be used; the message names the field."""


@dataclass(frozen=True, kw_only=True)
class CameraView:
    """One camera: its image size and its ground-plane homography (map [m] -> pixel).

    :param calibration: the camera's lens and pose (None: an ideal pinhole, the homography
        alone).
    """

    name: str
    width_px: int
    height_px: int
    homography: Matrix3
    calibration: Calibration | None = None

    def __post_init__(self) -> None:
        _check_view(self.name, self.width_px, self.height_px, self.homography, 'view')

    @property
    def h(self) -> NDArray[np.float64]:
        """The homography as a 3 x 3 array (map [m] -> pixel)."""
        return np.array(self.homography, dtype=np.float64)

    def to_pixel(self, x: ArrayLike, y: ArrayLike) -> tuple[NDArray[np.float64],
                                                            NDArray[np.float64]]:
        """Sub-pixel image coordinates (u, v) of map points (x, y) [m]."""
        return _apply(self.h, x, y)

    def to_map(self, u: ArrayLike, v: ArrayLike) -> tuple[NDArray[np.float64],
                                                          NDArray[np.float64]]:
        """Map coordinates (x, y) [m] of image points (u, v) [px]."""
        return _apply(np.linalg.inv(self.h).astype(np.float64), u, v)

    def heading_to_map(self, u: float, v: float, theta_image: float) -> float:
        """The heading in frame map [rad] of ``theta_image`` seen at pixel (u, v).

        ``theta_image`` is counter-clockwise from +u with v up (the image read as a map).
        """
        eps = 0.5  # [px]
        us = np.array([u, u + eps * math.cos(theta_image)])
        vs = np.array([v, v - eps * math.sin(theta_image)])
        x, y = self.to_map(us, vs)
        return math.atan2(float(y[1] - y[0]), float(x[1] - x[0]))

    def resolution(self) -> float:
        """Metres per pixel at the image centre: sqrt of the pixel -> map Jacobian's |det|."""
        u, v = (self.width_px - 1) / 2, (self.height_px - 1) / 2
        x, y = self.to_map(np.array([u, u + 1, u]), np.array([v, v, v + 1]))
        jac = np.array([[x[1] - x[0], x[2] - x[0]], [y[1] - y[0], y[2] - y[0]]])
        return math.sqrt(abs(float(np.linalg.det(jac))))

    def border_distance(self, u: float, v: float) -> float:
        """Distance [px] from pixel (u, v) to the nearest side of the image."""
        return min(u + 0.5, v + 0.5, self.width_px - 0.5 - u, self.height_px - 0.5 - v)


@dataclass(frozen=True, kw_only=True)
class CameraArray:
    """The views of an array and their tiling: ``columns`` tiles per row, row-major."""

    views: tuple[CameraView, ...]
    columns: int

    def __post_init__(self) -> None:
        _check_array(self.views, self.columns, '')

    @property
    def calibrated(self) -> bool:
        """Whether the views are calibrated cameras (lens and pose), not homographies alone."""
        return self.views[0].calibration is not None

    @property
    def rows(self) -> int:
        """Tile rows of the tiled image."""
        return -(-len(self.views) // self.columns)

    @property
    def tiled_size(self) -> tuple[int, int]:
        """(width, height) [px] of the tiled image."""
        v = self.views[0]
        return v.width_px * self.columns, v.height_px * self.rows

    def tile_origin(self, index: int) -> tuple[int, int]:
        """(u, v) [px] of view ``index``'s top-left pixel in the tiled image."""
        v = self.views[index]
        return (index % self.columns) * v.width_px, (index // self.columns) * v.height_px

    def split(self, tiled: NDArray[Any]) -> list[NDArray[Any]]:
        """The views of a tiled image (views into it, not copies)."""
        if (tiled.shape[1], tiled.shape[0]) != self.tiled_size:
            raise ValueError(f'tiled image {tiled.shape[1]} x {tiled.shape[0]} is not the '
                             f"array's {self.tiled_size[0]} x {self.tiled_size[1]}")
        out = []
        for i, view in enumerate(self.views):
            u0, v0 = self.tile_origin(i)
            out.append(tiled[v0:v0 + view.height_px, u0:u0 + view.width_px])
        return out

    def tile(self, images: list[NDArray[Any]]) -> NDArray[Any]:
        """One image of the views' images (a tile without a view stays black)."""
        width, height = self.tiled_size
        out = np.zeros((height, width, *images[0].shape[2:]), images[0].dtype)
        for parts, image in zip(self.split(out), images, strict=True):
            parts[...] = image
        return out


def grid_views(workspace_w: float, workspace_h: float, cols: int, rows: int, *,
               width_px: int = 320, height_px: int = 240,
               overlap: float = DEFAULT_OVERLAP) -> CameraArray:
    """A ``cols`` x ``rows`` array of axis-aligned views covering the workspace.

    Square pixels; neighbours share a band at least ``overlap`` [m] wide (wider along the
    side where the views' aspect ratio leaves room). Views are listed top row first, left
    to right, so the tiled image looks like the workspace.
    """
    if not (isinstance(cols, int) and isinstance(rows, int) and cols >= 1 and rows >= 1):
        raise CalibrationError(f'grid: expected [columns, rows] >= 1, got [{cols}, {rows}]')
    if not (math.isfinite(overlap) and overlap >= 0):
        raise CalibrationError(f'overlap: expected a finite number >= 0 [m], got {overlap}')
    res = max((workspace_w + (cols - 1) * overlap) / (cols * width_px),
              (workspace_h + (rows - 1) * overlap) / (rows * height_px))  # [m/px]
    vw, vh = res * width_px, res * height_px
    if (cols > 1 and vw >= workspace_w) or (rows > 1 and vh >= workspace_h):
        raise CalibrationError(f'grid: in a {cols} x {rows} array of {width_px} x {height_px} '
                               f'px views with an overlap of {overlap} m, each view spans the '
                               'whole workspace along one side: use fewer views along it')
    views = []
    for j in range(rows):
        top = workspace_h - j * (workspace_h - vh) / (rows - 1) if rows > 1 else (
            workspace_h + vh) / 2
        for i in range(cols):
            left = i * (workspace_w - vw) / (cols - 1) if cols > 1 else (workspace_w - vw) / 2
            h = ((1 / res, 0.0, -left / res - 0.5), (0.0, -1 / res, top / res - 0.5),
                 (0.0, 0.0, 1.0))
            views.append(CameraView(name=f'cam_{j}_{i}', width_px=width_px,
                                    height_px=height_px, homography=h))
    return CameraArray(views=tuple(views), columns=cols)


def parse_array(doc: Any, where: str = '') -> CameraArray:
    """A camera array from a calibration document (``columns``, ``views``)."""
    prefix = f'{where}.' if where else ''
    data = _mapping(doc, where or 'document')
    _reject_unknown(data, {'columns', 'views'}, prefix)
    items = data.get('views')
    if not isinstance(items, list) or not items:
        raise CalibrationError(f'{prefix}views: expected a non-empty list of views')
    views = tuple(_parse_view(item, f'{prefix}views[{i}]') for i, item in enumerate(items))
    columns = data.get('columns', math.ceil(math.sqrt(len(views))))
    if isinstance(columns, bool) or not isinstance(columns, int):
        raise CalibrationError(f'{prefix}columns: expected an integer, got {columns!r}')
    _check_array(views, columns, prefix)
    return CameraArray(views=views, columns=columns)


def parse_cameras(doc: Any, width: float, height: float, where: str = 'cameras') -> CameraArray:
    """A world file's ``cameras``: ``{grid: [cols, rows], overlap: m}`` or a calibration."""
    data = _mapping(doc, where)
    if 'grid' not in data:
        return parse_array(data, where)
    _reject_unknown(data, {'grid', 'overlap', 'width_px', 'height_px'}, f'{where}.')
    grid = data['grid']
    if not (isinstance(grid, list) and len(grid) == 2
            and all(isinstance(n, int) and not isinstance(n, bool) and 1 <= n <= 8
                    for n in grid)):
        raise CalibrationError(f'{where}.grid: expected [columns, rows], integers 1 to 8, '
                               f'got {grid!r}')
    overlap = _number(data.get('overlap', DEFAULT_OVERLAP), f'{where}.overlap')
    size = [data.get(k, d) for k, d in (('width_px', 320), ('height_px', 240))]
    for key, n in zip(('width_px', 'height_px'), size, strict=True):
        _pixels(n, f'{where}.{key}')
    try:
        return grid_views(width, height, grid[0], grid[1], width_px=size[0],
                          height_px=size[1], overlap=overlap)
    except CalibrationError as exc:
        raise CalibrationError(f'{where}.{exc}') from None


def array_document(array: CameraArray) -> dict[str, Any]:
    """The calibration document of an array (what ``write_calibration`` writes)."""
    return {'columns': array.columns,
            'views': [{'name': v.name, **calibration_document(v.calibration)}
                      if v.calibration is not None else
                      {'name': v.name, 'width_px': v.width_px, 'height_px': v.height_px,
                       'homography': [list(row) for row in v.homography]}
                      for v in array.views]}


def write_calibration(path: str | Path, array: CameraArray) -> None:
    """Write an array's calibration file (YAML; floats exact to the bit)."""
    text = ('# ispace camera array: [u, v, 1] ~ homography [x, y, 1], map [m] -> pixel\n'
            + yaml.safe_dump(array_document(array), sort_keys=False, default_flow_style=None))
    Path(path).write_text(text)


def load_calibration(path: str | Path) -> CameraArray:
    """Read and validate a calibration file.

    :raises CalibrationError: naming the file and the first missing or bad field.
    """
    try:
        doc = yaml.safe_load(Path(path).read_text())
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise CalibrationError(f'calibration {path}: cannot read: {exc}') from None
    try:
        return parse_array(doc)
    except CalibrationError as exc:
        raise CalibrationError(f'calibration {path}: {exc}') from None


def _apply(h: NDArray[np.float64], a: ArrayLike, b: ArrayLike) -> tuple[NDArray[np.float64],
                                                                         NDArray[np.float64]]:
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    w = h[2, 0] * a + h[2, 1] * b + h[2, 2]
    return (h[0, 0] * a + h[0, 1] * b + h[0, 2]) / w, (h[1, 0] * a + h[1, 1] * b + h[1, 2]) / w


def _mapping(doc: Any, where: str) -> Mapping[str, Any]:
    if not isinstance(doc, Mapping):
        raise CalibrationError(f'{where}: expected a mapping, got {_short(doc)}')
    return doc


def _reject_unknown(data: Mapping[str, Any], known: set[str], prefix: str) -> None:
    unknown = sorted(str(k) for k in set(data) - known)
    if unknown:
        raise CalibrationError(f'{prefix}{unknown[0]}: unknown field')


def _short(value: Any, limit: int = 60) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[:limit] + '...'


def _number(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise CalibrationError(f'{where}: expected a finite number, got {_short(value)}')
    return float(value)


def _pixels(value: Any, where: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not (
            MIN_SIDE <= value <= MAX_SIDE):
        raise CalibrationError(f'{where}: expected an integer in [{MIN_SIDE}, {MAX_SIDE}] '
                               f'px, got {_short(value)}')
    return value


def calibrated_view(name: str, cal: Calibration) -> CameraView:
    """The view of a calibrated camera: its floor homography to undistorted pixels."""
    h = cal.homography(0.0)
    rows = tuple(tuple(float(c) for c in row) for row in h)
    return CameraView(name=name, width_px=cal.width_px, height_px=cal.height_px,
                      homography=cast('Matrix3', rows), calibration=cal)


def _parse_view(item: Any, where: str) -> CameraView:
    data = _mapping(item, where)
    if 'camera_matrix' in data:  # a camera's calibration with a name
        name = data.get('name')
        if not isinstance(name, str) or not name:
            raise CalibrationError(f'{where}.name: expected a non-empty string, got '
                                   f'{_short(name)}')
        try:
            cal = parse_calibration({k: v for k, v in data.items() if k != 'name'}, where)
        except CalibrationFileError as exc:
            raise CalibrationError(str(exc)) from None
        return calibrated_view(name, cal)
    _reject_unknown(data, {'name', 'width_px', 'height_px', 'homography'}, f'{where}.')
    for key in ('name', 'width_px', 'height_px', 'homography'):
        if key not in data:
            raise CalibrationError(f'{where}.{key}: missing')
    h = data['homography']
    if not (isinstance(h, list) and len(h) == 3
            and all(isinstance(row, list) and len(row) == 3 for row in h)):
        raise CalibrationError(f'{where}.homography: expected a 3 x 3 list of numbers')
    rows = tuple(tuple(_number(c, f'{where}.homography') for c in row) for row in h)
    name, width, height = data['name'], data['width_px'], data['height_px']
    _check_view(name, width, height, rows, where)
    return CameraView(name=name, width_px=width, height_px=height,
                      homography=cast('Matrix3', rows))


def _check_view(name: Any, width: Any, height: Any, homography: Any, where: str) -> None:
    """Refuse a view with a bad name, size or homography, naming the field."""
    if not isinstance(name, str) or not name:
        raise CalibrationError(f'{where}.name: expected a non-empty string, got {_short(name)}')
    _pixels(width, f'{where}.width_px')
    _pixels(height, f'{where}.height_px')
    h = np.asarray(homography, dtype=float)
    if h.shape != (3, 3) or not np.isfinite(h).all():
        raise CalibrationError(f'{where}.homography: expected a finite 3 x 3 matrix')
    if np.linalg.cond(h) > 1e12:
        raise CalibrationError(f'{where}.homography: singular (not invertible)')
    # Every pixel of the image must see the ground plane in front of the camera: the
    # homogeneous scale of the image corners' map points keeps one sign (no horizon).
    us = np.array([-0.5, width - 0.5, width - 0.5, -0.5])
    vs = np.array([-0.5, -0.5, height - 0.5, height - 0.5])
    w = np.linalg.inv(h)[2] @ np.stack([us, vs, np.ones(4)])
    if not (np.all(w > 0) or np.all(w < 0)):
        raise CalibrationError(f'{where}.homography: the image of {name!r} reaches '
                               'the horizon (not a view of the floor)')


def _check_array(views: tuple[CameraView, ...], columns: Any, prefix: str) -> None:
    """Refuse an array with no views, duplicate names, mixed sizes or a bad tiling."""
    if not views:
        raise CalibrationError(f'{prefix}views: expected at least one view')
    names = [v.name for v in views]
    for i, name in enumerate(names):
        if name in names[:i]:
            raise CalibrationError(f'{prefix}views[{i}].name: {name!r} is used twice')
    first = views[0]
    for i, v in enumerate(views):
        if (v.calibration is None) != (first.calibration is None):
            raise CalibrationError(
                f'{prefix}views[{i}]: every view must be of the kind of views[0] (a camera '
                'calibration, with camera_matrix, or a homography alone)')
        if v.calibration is not None and first.calibration is not None and (
                v.calibration.cell_size != first.calibration.cell_size):
            raise CalibrationError(
                f'{prefix}views[{i}].cell_size: every view must have the cell of views[0] '
                f'({first.calibration.cell_size} m), got {v.calibration.cell_size}')
        if (v.width_px, v.height_px) != (first.width_px, first.height_px):
            raise CalibrationError(
                f'{prefix}views[{i}].width_px: every view must have the size of views[0] '
                f'({first.width_px} x {first.height_px}), got {v.width_px} x {v.height_px}')
    c = columns
    if isinstance(c, bool) or not isinstance(c, int) or not 1 <= c <= len(views):
        raise CalibrationError(f'{prefix}columns: expected an integer in [1, {len(views)}], '
                               f'got {_short(c)}')
    width, height = first.width_px * c, first.height_px * -(-len(views) // c)
    if width > MAX_SIDE or height > MAX_SIDE:
        raise CalibrationError(f'{prefix}columns: the tiled image {width} x {height} has a '
                               f'side above {MAX_SIDE} px')
