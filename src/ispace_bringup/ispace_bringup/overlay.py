"""Pictures of a run (no ROS imports): the camera overlay and the error plot.

The overlay draws, on a camera frame (BGR, top row first), the edge map (red), the
guidance field (arrows, every ``arrow_every`` cells), the ideal path (blue), the driven
trajectory (green) and the goal (a ring). Grids and fields are bottom row first, paths
are map coordinates [m]; all are converted with ``ispace_common.geometry``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import cv2
import numpy as np
from ispace_common.geometry import grid_to_image, map_to_pixel
from numpy.typing import ArrayLike, NDArray

_EDGE_BGR = (40, 40, 235)
_FIELD_BGR = (150, 150, 150)
_IDEAL_BGR = (220, 120, 20)
_DRIVEN_BGR = (30, 170, 30)
_GOAL_BGR = (0, 160, 255)


def _polyline_px(points_m: NDArray[np.float64], resolution: float, height: int,
                 scale: int) -> NDArray[np.int32]:
    u, v = map_to_pixel(points_m[:, 0], points_m[:, 1], resolution, height)
    return np.rint(np.stack([(u + 0.5) * scale, (v + 0.5) * scale], axis=1)).astype(np.int32)


def draw_overlay(
    frame: NDArray[np.uint8],
    resolution: float,
    *,
    edges: NDArray[np.bool_] | None = None,
    field: tuple[NDArray[np.floating[Any]], NDArray[np.floating[Any]]] | None = None,
    ideal_path: ArrayLike | None = None,
    trajectory: ArrayLike | None = None,
    goal: tuple[float, float] | None = None,
    scale: int = 2,
    arrow_every: int = 12,
) -> NDArray[np.uint8]:
    """The annotated frame, enlarged ``scale`` times so thin lines stay readable.

    :param resolution: metres per pixel of ``frame`` (and cell size of the grids).
    :param edges: edge map, bottom row first, same size as the frame.
    :param field: (vx, vy), bottom row first, unit vectors along map x and y.
    """
    h, w = frame.shape[:2]
    out = np.asarray(cv2.resize(frame, (w * scale, h * scale),
                                interpolation=cv2.INTER_NEAREST), dtype=np.uint8)
    if edges is not None:
        img_edges = grid_to_image(np.asarray(edges, dtype=bool))
        big = cv2.resize(img_edges.astype(np.uint8), (w * scale, h * scale),
                         interpolation=cv2.INTER_NEAREST).astype(bool)
        out[big] = _EDGE_BGR
    if field is not None:
        vx, vy = (grid_to_image(np.asarray(a)) for a in field)
        half = arrow_every // 2
        for v in range(half, h, arrow_every):
            for u in range(half, w, arrow_every):
                dx, dy = float(vx[v, u]), -float(vy[v, u])  # image v grows downwards
                if dx == 0.0 and dy == 0.0:
                    continue
                p0 = ((u + 0.5) * scale, (v + 0.5) * scale)
                p1 = (p0[0] + dx * 0.4 * arrow_every * scale, p0[1] + dy * 0.4 * arrow_every
                      * scale)
                cv2.arrowedLine(out, tuple(map(round, p0)), tuple(map(round, p1)),
                                _FIELD_BGR, 1, cv2.LINE_AA, tipLength=0.35)
    for path, colour in ((ideal_path, _IDEAL_BGR), (trajectory, _DRIVEN_BGR)):
        points = np.asarray(path, dtype=float).reshape(-1, 2) if path is not None else None
        if points is not None and len(points) >= 2:
            pts = _polyline_px(points, resolution, h, scale)
            cv2.polylines(out, [pts], False, colour, 2, cv2.LINE_AA)
    if goal is not None:
        g = _polyline_px(np.asarray([goal], dtype=float), resolution, h, scale)[0]
        cv2.circle(out, (int(g[0]), int(g[1])), 4 * scale, _GOAL_BGR, 2, cv2.LINE_AA)
    return out


def plot_error(path: Path, *, times: NDArray[np.float64], error_cm: NDArray[np.float64],
               title: str) -> None:
    """Distance error [cm] against time [s], with its mean and max (paper Fig. 18)."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 3.2), dpi=110)
    ax.plot(times, error_cm, color='tab:blue', lw=1.2, label='distance error')
    if len(error_cm):
        ax.axhline(float(np.mean(error_cm)), color='tab:green', ls='--', lw=1,
                   label=f'mean {np.mean(error_cm):.2f} cm')
        ax.axhline(float(np.max(error_cm)), color='tab:red', ls=':', lw=1,
                   label=f'max {np.max(error_cm):.2f} cm')
    ax.set_xlabel('time [s]')
    ax.set_ylabel('distance to the ideal path [cm]')
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(loc='upper right', fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
