"""The paper's baseline perception (Sec. V.A): 20 x 20 circular templates, cv2.matchTemplate.

No ROS imports. The paper pasted circular templates on the obstacles and on the UGV and
matched one fixed-size template (no zoom); an obstacle is then known only by its centre, and
the planner keeps out of a safety disc of radius ``r_safe`` around it. Here:

- obstacles: a filled disc template is matched (correlation) against an *objectness*
  image, each pixel's colour distance to the floor (the image's median colour), so any
  obstacle colour matches; peaks of mean objectness above ``min_objectness``, at least
  ``min_separation`` apart, are obstacle centres. Big obstacles give several centres, each
  with ``r_safe``.
- the UGV: the marker averaged over all headings (a circular, rotation-invariant template)
  is matched on the colour image for the position; the heading is the best of
  ``heading_steps`` rotated renderings of the full marker (``ispace_common.markers``)
  matched around that position, refined by a parabola.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Any, cast

import cv2
import numpy as np
from ispace_common.geometry import pixel_to_map
from numpy.typing import NDArray

from ispace_common import markers


@dataclass(frozen=True, kw_only=True)
class TemplateConfig:
    """Parameters of the template-matching baseline.

    :param size_px: template side [px] (the paper's 20).
    :param threshold: least normalised correlation of a UGV match.
    :param min_separation_px: least distance between two reported centres [px].
    :param safety_radius: r_safe, the disc kept clear around each obstacle centre [m].
    :param body_radius: the UGV body radius [m] (its template's disc).
    :param heading_steps: rotated UGV templates tried (360 / steps degrees apart).
    :param min_objectness: least mean colour distance to the floor under an obstacle match.
    :param min_ugv_contrast: least grey-level standard deviation under a UGV match.
    """

    size_px: int = 20
    threshold: float = 0.5
    min_separation_px: int = 20
    safety_radius: float = 0.3  # [m]
    body_radius: float = 0.12  # [m]
    heading_steps: int = 36
    min_objectness: float = 40.0  # [colour distance, 0-441]
    min_ugv_contrast: float = 25.0  # [grey levels]


@dataclass(frozen=True, kw_only=True)
class ObstacleMatch:
    """An obstacle centre found by template matching, with the safety radius around it [m].

    ``score`` is the mean colour distance to the floor under the template, over its maximum.
    """

    x: float
    y: float
    radius: float
    score: float


@lru_cache(maxsize=16)
def disc_template(size_px: int = 20, radius_px: float | None = None) -> NDArray[np.float32]:
    """A ``size_px`` square template of a filled, anti-aliased disc (1 inside, 0 outside)."""
    r = size_px / 2.0 if radius_px is None else float(radius_px)
    c = (size_px - 1) / 2.0
    yy, xx = np.mgrid[0:size_px, 0:size_px].astype(np.float32)
    d = np.hypot(xx - c, yy - c)
    disc: NDArray[np.float32] = np.clip(r + 0.5 - d, 0.0, 1.0).astype(np.float32)
    return disc


def match_template(image: NDArray[Any], template: NDArray[Any]) -> NDArray[np.float32]:
    """Normalised correlation (TM_CCOEFF_NORMED) of ``template`` at every position.

    The result has shape (H - h + 1, W - w + 1); entry (v, u) is the match with the
    template's top-left corner at (u, v).
    """
    score = cv2.matchTemplate(np.asarray(image, np.float32), np.asarray(template, np.float32),
                              cv2.TM_CCOEFF_NORMED)
    return cast('NDArray[np.float32]', score)  # float32 in, float32 out


def window_std(image: NDArray[Any], size_px: int) -> NDArray[np.float32]:
    """Standard deviation of ``image`` in every ``size_px`` window.

    Laid out like ``match_template``'s result: entry (v, u) is the window with top-left
    corner (u, v).
    """
    img = np.asarray(image, np.float32)
    ones = np.full((size_px, size_px), 1.0 / size_px**2, np.float32)
    mean = cv2.matchTemplate(img, ones, cv2.TM_CCORR)
    mean_sq = cv2.matchTemplate(img * img, ones, cv2.TM_CCORR)
    return np.sqrt(np.maximum(mean_sq - mean * mean, 0.0))


def find_peaks(response: NDArray[np.float32], *, threshold: float,
               min_separation: int) -> list[tuple[int, int, float]]:
    """Local maxima (u, v, score) of a response above ``threshold``, best first.

    A maximum is kept when it is the largest value within ``min_separation`` pixels
    (a grey-level dilation test), then closer duplicates are dropped greedily.
    """
    k = 2 * max(1, int(min_separation) // 2) + 1
    local_max = cv2.dilate(response, np.ones((k, k), np.uint8))
    vs, us = np.nonzero((response >= local_max) & (response >= threshold))
    order = np.argsort(-response[vs, us])
    kept: list[tuple[int, int, float]] = []
    for i in order:
        u, v = int(us[i]), int(vs[i])
        if all((u - ku) ** 2 + (v - kv) ** 2 >= min_separation**2 for ku, kv, _ in kept):
            kept.append((u, v, float(response[v, u])))
    return kept


def objectness(bgr: NDArray[np.uint8]) -> NDArray[np.float32]:
    """Each pixel's colour distance to the floor, taken as the image's median colour."""
    img = bgr.astype(np.float32)
    floor = np.median(bgr.reshape(-1, 3)[::7], axis=0).astype(np.float32)
    distance: NDArray[np.float32] = np.sqrt(((img - floor) ** 2).sum(axis=2))
    return distance


def detect_obstacles(bgr: NDArray[np.uint8], resolution: float, *,
                     config: TemplateConfig = TemplateConfig()) -> list[ObstacleMatch]:
    """Obstacle centres by 20 x 20 disc-template matching, each with ``safety_radius``.

    :param resolution: metres per pixel; map origin at the image's bottom-left corner.
    """
    tmpl = disc_template(config.size_px)
    # Matched filter (TM_CCORR with the disc normalised to sum 1): the mean objectness
    # under the disc. Unlike TM_CCOEFF_NORMED it also peaks inside obstacles larger than
    # the template, which then get several centres.
    response = cast('NDArray[np.float32]',  # float32 in, float32 out
                    cv2.matchTemplate(objectness(bgr), tmpl / tmpl.sum(), cv2.TM_CCORR))
    half = (config.size_px - 1) / 2.0
    found = []
    for u, v, mean in find_peaks(response, threshold=config.min_objectness,
                                 min_separation=config.min_separation_px):
        x, y = pixel_to_map(u + half, v + half, resolution, bgr.shape[0])
        found.append(ObstacleMatch(x=float(x), y=float(y), radius=config.safety_radius,
                                   score=mean / 441.7))
    return found


@lru_cache(maxsize=64)
def marker_template(size_px: int, radius_px: float, *, theta: float,
                    marker_id: int) -> NDArray[np.float32]:
    """The UGV top marker (``ispace_common.markers``) at heading ``theta`` on a grey floor.

    The template is a BGR float image, ``size_px`` square, centred.
    """
    scale = 16
    img = np.full((size_px * scale, size_px * scale, 3), 190, np.uint8)
    c = np.array([(size_px * scale - 1) / 2.0] * 2)
    r = radius_px * scale
    head = np.array([math.cos(theta), -math.sin(theta)])  # image v grows downwards
    cv2.circle(img, tuple(np.rint(c).astype(int)), round(r), markers.BODY_BGR, -1)
    for off, rad, col in ((markers.ID_OFFSET, markers.ID_RADIUS,
                           markers.MARKER_PALETTE_BGR[marker_id]),
                          (markers.HEADING_OFFSET, markers.HEADING_RADIUS, markers.HEADING_BGR)):
        p = np.rint(c + off * r * head).astype(int)
        cv2.circle(img, tuple(p), round(rad * r), col, -1)
    small = cv2.resize(img, (size_px, size_px), interpolation=cv2.INTER_AREA)
    return small.astype(np.float32)


@lru_cache(maxsize=16)
def circular_marker_template(size_px: int, radius_px: float, *, marker_id: int = 0,
                             steps: int = 36) -> NDArray[np.float32]:
    """The marker averaged over all headings: a rotation-invariant (circular) template."""
    rotated = [marker_template(size_px, radius_px, theta=2 * math.pi * k / steps,
                               marker_id=marker_id) for k in range(steps)]
    mean: NDArray[np.float32] = np.mean(rotated, axis=0).astype(np.float32)
    return mean


def locate_ugv(bgr: NDArray[np.uint8], resolution: float, *, marker_id: int = 0,
               config: TemplateConfig = TemplateConfig()) -> tuple[float, float, float] | None:
    """(x, y, theta) [m, rad] of the best UGV match, or ``None`` below ``threshold``.

    Position from the circular marker template (the whole frame), heading from rotated marker
    templates matched within 2 px of that position. ``marker_id`` picks the id colour of
    the rotated templates (the paper's baseline had one UGV).
    """
    size = config.size_px
    r_px = config.body_radius / resolution
    img = bgr.astype(np.float32)
    response = match_template(img, circular_marker_template(
        size, r_px, marker_id=marker_id, steps=config.heading_steps))
    # Normalised correlation ignores contrast: a faint floor blotch can match the shape.
    low = bgr.min(axis=2).astype(np.float32)
    response = np.where(window_std(low, size) >= config.min_ugv_contrast, response, -1.0)
    _, score, _, (u0, v0) = cv2.minMaxLoc(response)
    if score < config.threshold:
        return None
    pad = 2
    va, ua = max(0, v0 - pad), max(0, u0 - pad)
    patch = img[va:v0 + pad + size, ua:u0 + pad + size]
    steps = config.heading_steps
    scores = np.empty(steps)
    where = []
    for k in range(steps):  # a few dozen small matches, not a loop over pixels
        t = marker_template(size, r_px, theta=2 * math.pi * k / steps, marker_id=marker_id)
        res = match_template(patch, t)
        _, s, _, loc = cv2.minMaxLoc(res)
        scores[k] = s
        where.append(loc)
    k = int(np.argmax(scores))
    a, b, c = scores[k - 1], scores[k], scores[(k + 1) % steps]
    denom = a - 2 * b + c
    frac = 0.5 * (a - c) / denom if abs(denom) > 1e-9 else 0.0
    theta = 2 * math.pi * (k + float(np.clip(frac, -0.5, 0.5))) / steps
    du, dv = where[k]
    half = (size - 1) / 2.0
    x, y = pixel_to_map(ua + du + half, va + dv + half, resolution, bgr.shape[0])
    return float(x), float(y), float(math.remainder(theta, 2 * math.pi))
