"""Pictures of a run (no ROS imports): the camera overlay and the error plot.

The overlay draws, on a camera frame (BGR, top row first), the edge map (red), the
guidance field (arrows, every ``arrow_every`` cells), the ideal path (blue), the driven
trajectory (green) and the goal (a ring); the fleet overlay every robot's paths and goal.
Grids and fields are bottom row first, paths are map coordinates [m]; all are converted
with ``ispace_common.geometry``.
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
    draw_paths(out, resolution, [(ideal_path, _IDEAL_BGR), (trajectory, _DRIVEN_BGR)],
               scale=scale)
    if goal is not None:
        draw_goal(out, resolution, goal, _GOAL_BGR, scale=scale)
    return out


def draw_paths(out: NDArray[np.uint8], resolution: float,
               paths: list[tuple[ArrayLike | None, tuple[int, int, int]]], *,
               scale: int = 2) -> None:
    """Draw each (points [m], BGR colour) path in place on an image enlarged ``scale`` times."""
    h = out.shape[0] // scale
    for path, colour in paths:
        points = np.asarray(path, dtype=float).reshape(-1, 2) if path is not None else None
        if points is not None and len(points) >= 2:
            pts = _polyline_px(points, resolution, h, scale)
            cv2.polylines(out, [pts], False, colour, 2, cv2.LINE_AA)


def draw_goal(out: NDArray[np.uint8], resolution: float, goal: tuple[float, float],
              colour: tuple[int, int, int], *, scale: int = 2) -> None:
    """Draw a goal ring in place on an image enlarged ``scale`` times."""
    g = _polyline_px(np.asarray([goal], dtype=float), resolution, out.shape[0] // scale,
                     scale)[0]
    cv2.circle(out, (int(g[0]), int(g[1])), 4 * scale, colour, 2, cv2.LINE_AA)


# One colour per robot of a fleet overlay (BGR), by its index in the world's list.
FLEET_BGR = ((30, 170, 30), (200, 60, 200), (20, 140, 230), (200, 160, 20), (60, 60, 200))


def draw_fleet(frame: NDArray[np.uint8], resolution: float, *,
               trajectories: list[ArrayLike], ideal_paths: list[ArrayLike | None],
               goals: list[tuple[float, float]], scale: int = 2) -> NDArray[np.uint8]:
    """The camera frame with every robot's ideal path (thin), driven path and goal.

    Robot k is drawn in ``FLEET_BGR[k]``; its ideal path in a lighter shade of it.
    """
    h, w = frame.shape[:2]
    out = np.asarray(cv2.resize(frame, (w * scale, h * scale),
                                interpolation=cv2.INTER_NEAREST), dtype=np.uint8)
    for k, (traj, ideal, goal) in enumerate(zip(trajectories, ideal_paths, goals,
                                                strict=True)):
        colour = FLEET_BGR[k % len(FLEET_BGR)]
        light = tuple(int(c + (255 - c) * 0.5) for c in colour)
        draw_paths(out, resolution, [(ideal, (light[0], light[1], light[2])), (traj, colour)],
                   scale=scale)
        draw_goal(out, resolution, goal, colour, scale=scale)
    return out


def _time_plot(path: Path, *, times: NDArray[np.float64], values: NDArray[np.float64],
               label: str, lines: list[tuple[float, str, str, str]], ylabel: str,
               title: str) -> None:
    """One quantity against time [s] with horizontal lines (value, colour, style, label)."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 3.2), dpi=110)
    ax.plot(times, values, color='tab:blue', lw=1.2, label=label)
    for y, colour, style, text in lines:
        ax.axhline(y, color=colour, ls=style, lw=1, label=text)
    ax.set_xlabel('time [s]')
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(loc='upper right', fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def plot_error(path: Path, *, times: NDArray[np.float64], error_cm: NDArray[np.float64],
               title: str) -> None:
    """Distance error [cm] against time [s], with its mean and max (paper Fig. 18)."""
    lines = []
    if len(error_cm):
        mean, top = float(np.mean(error_cm)), float(np.max(error_cm))
        lines = [(mean, 'tab:green', '--', f'mean {mean:.2f} cm'),
                 (top, 'tab:red', ':', f'max {top:.2f} cm')]
    _time_plot(path, times=times, values=error_cm, label='distance error', lines=lines,
               ylabel='distance to the ideal path [cm]', title=title)


def plot_min_distance(path: Path, *, times: NDArray[np.float64], distance_m: NDArray[np.float64],
                      contact_m: float, title: str) -> None:
    """D_M, the least distance between robot centres [m], against time [s] (Figs. 28, 29).

    :param contact_m: the distance at which two bodies touch (drawn as a line).
    """
    lines = [(contact_m, 'tab:red', ':', f'contact {contact_m:.2f} m')]
    if len(distance_m):
        least = float(np.min(distance_m))
        lines.append((least, 'tab:green', '--', f'min {least:.3f} m'))
    _time_plot(path, times=times, values=distance_m, label='$D_M$', lines=lines,
               ylabel='least distance between robots [m]', title=title)
