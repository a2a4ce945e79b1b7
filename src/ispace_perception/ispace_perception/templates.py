"""The paper's baseline perception (Sec. V.A): 20 x 20 circular templates, cv2.matchTemplate.

No ROS imports. The paper pasted circular templates on the obstacles and on the UGV and
matched one fixed-size template (no zoom); an obstacle is then known only by its centres,
and the planner keeps out of a safety disc of radius ``r_safe`` around each. Here:

- obstacles: a filled disc template is correlated with an *objectness* mask (pixels whose
  colour distance to the floor, the image's median colour, is at least ``min_objectness``),
  so any obstacle colour matches. The response is the fraction of the template on object
  pixels; the best match of every ``centre_spacing_px`` square block of positions, if its
  fraction is at least ``min_fraction``, is a centre, moved to the centroid of the object
  pixels under the template. An obstacle of any size thus gets centres all over it, and a
  disc of ``safety_radius`` around each covers it (the NC never learns its size or shape).
- the UGV: the marker averaged over all headings (a circular, rotation-invariant template)
  is matched on the colour image for the position, the strongest few matches being checked
  for the id colour of ``marker_id``; the heading is the best of ``heading_steps`` rotated
  renderings of the full marker (``ispace_common.markers``) matched around that position,
  refined by a parabola.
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
    :param min_fraction: least fraction of the obstacle template on object pixels.
    :param centre_spacing_px: side of the blocks of match positions that give one centre
        each [px]: dense centres make the discs' union hug the obstacle.
    :param safety_radius: r_safe, the disc taken as obstacle around each centre [m].
    :param body_radius: the UGV body radius [m] (its template's disc).
    :param heading_steps: rotated UGV templates tried (360 / steps degrees apart).
    :param min_objectness: least colour distance to the floor of an object pixel.
    :param min_ugv_contrast: least grey-level standard deviation under a UGV match.
    """

    size_px: int = 20
    threshold: float = 0.5
    min_fraction: float = 0.3
    centre_spacing_px: int = 3
    safety_radius: float = 0.0875  # [m]
    body_radius: float = 0.12  # [m]
    heading_steps: int = 36
    min_objectness: float = 40.0  # [colour distance, 0-441]
    min_ugv_contrast: float = 25.0  # [grey levels]


@dataclass(frozen=True, kw_only=True)
class ObstacleMatch:
    """An obstacle centre found by template matching, with the safety radius around it [m].

    ``score`` is the fraction of the template on object pixels.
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


def object_mask(bgr: NDArray[np.uint8], min_objectness: float) -> NDArray[np.bool_]:
    """Pixels whose colour distance to the floor (``objectness``) is ``min_objectness`` or more."""
    mask: NDArray[np.bool_] = objectness(bgr) >= min_objectness
    return mask


def match_discs(mask: NDArray[np.bool_], *, size_px: int, min_fraction: float,
                spacing_px: int) -> tuple[NDArray[np.float64], NDArray[np.float64],
                                          NDArray[np.float64]]:
    """Obstacle centres (u, v) [px] and their match fractions: disc templates on ``mask``.

    The template is matched at every position whose centre lies in the image (the outside
    counts as free), the response being the fraction of the disc on ``mask``. The best
    position of each ``spacing_px`` square block is kept when its fraction is at least
    ``min_fraction``, and moved to the centroid of the mask pixels under its template, so a
    centre lies inside the obstacle it matched (on the middle line of a thin one).
    """
    pad = size_px // 2
    m = cv2.copyMakeBorder(mask.astype(np.float32), pad, pad, pad, pad,
                           cv2.BORDER_CONSTANT, value=0.0)
    t = disc_template(size_px)
    t = (t / t.sum()).astype(np.float32)
    h, w = m.shape
    cols = np.broadcast_to(np.arange(w, dtype=np.float32) - pad, (h, w))
    rows = np.broadcast_to(np.arange(h, dtype=np.float32)[:, None] - pad, (h, w))
    m0 = cv2.matchTemplate(m, t, cv2.TM_CCORR)
    s = max(1, int(spacing_px))
    fh, fw = m0.shape
    bh, bw = -(-fh // s), -(-fw // s)
    blocks = np.full((bh * s, bw * s), -1.0, np.float32)
    blocks[:fh, :fw] = m0
    blocks = blocks.reshape(bh, s, bw, s).transpose(0, 2, 1, 3).reshape(bh, bw, s * s)
    best = blocks.argmax(axis=2)
    bi, bj = np.nonzero(np.take_along_axis(blocks, best[..., None], 2)[..., 0] >= min_fraction)
    k = best[bi, bj]
    pv, pu = bi * s + k // s, bj * s + k % s
    if not len(pv):
        empty = np.zeros(0)
        return empty, empty, empty
    # the centroid of the mask under each kept template: sum(m x) / sum(m) over its window
    frac = m0[pv, pu].astype(np.float64)
    cu = cv2.matchTemplate(m * cols, t, cv2.TM_CCORR)[pv, pu] / frac
    cv = cv2.matchTemplate(m * rows, t, cv2.TM_CCORR)[pv, pu] / frac
    return cu, cv, frac


def obstacle_centres(bgr: NDArray[np.uint8], *, config: TemplateConfig = TemplateConfig(),
                     keep_out: NDArray[np.bool_] | None = None) -> tuple[
                         NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Obstacle centres (u, v) [px] of a BGR frame and their match fractions (``match_discs``).

    :param keep_out: pixels that are never object pixels (the UGV's own body).
    """
    mask = object_mask(bgr, config.min_objectness)
    if keep_out is not None:
        mask &= ~keep_out
    return match_discs(mask, size_px=config.size_px, min_fraction=config.min_fraction,
                       spacing_px=config.centre_spacing_px)


def detect_obstacles(bgr: NDArray[np.uint8], resolution: float, *,
                     config: TemplateConfig = TemplateConfig()) -> list[ObstacleMatch]:
    """Obstacle centres by 20 x 20 disc-template matching, each with ``safety_radius``.

    :param resolution: metres per pixel; map origin at the image's bottom-left corner.
    """
    cu, cv, frac = obstacle_centres(bgr, config=config)
    xs, ys = pixel_to_map(cu, cv, resolution, bgr.shape[0])
    return [ObstacleMatch(x=float(x), y=float(y), radius=config.safety_radius, score=float(f))
            for x, y, f in zip(xs, ys, frac, strict=True)]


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


def marker_colour_id(bgr: NDArray[np.uint8], u: float, v: float, radius_px: float) -> int | None:
    """The palette index of the id disc of a marker centred at pixel (u, v), or None.

    The most saturated samples on the circle the id disc's centre lies on (``ID_OFFSET`` R
    from the centre, whatever the heading) give its hue; the nearest palette hue within 40
    degrees is the id.
    """
    angles = np.linspace(0.0, 2 * math.pi, 48, endpoint=False)
    ring = abs(markers.ID_OFFSET) * radius_px
    us = np.clip(np.rint(u + ring * np.cos(angles)).astype(int), 0, bgr.shape[1] - 1)
    vs = np.clip(np.rint(v + ring * np.sin(angles)).astype(int), 0, bgr.shape[0] - 1)
    samples = bgr[vs, us].astype(np.float32)
    chroma = samples.max(axis=1) - samples.min(axis=1)
    top = samples[np.argsort(-chroma)[:6]].mean(axis=0)
    hues = [_hue_deg(np.asarray(c, np.float32)) for c in markers.MARKER_PALETTE_BGR]
    hue = _hue_deg(top)
    diffs = [abs((hue - h + 180.0) % 360.0 - 180.0) for h in hues]
    k = int(np.argmin(diffs))
    return k if diffs[k] <= 40.0 else None


def _hue_deg(bgr: NDArray[np.float32]) -> float:
    """Hue [deg, 0-360) of one BGR colour (OpenCV's HSV on floats)."""
    pixel = np.asarray(bgr, np.float32).reshape(1, 1, 3) / 255.0
    return float(cv2.cvtColor(pixel, cv2.COLOR_BGR2HSV)[0, 0, 0])


def _rotated_match(img: NDArray[np.float32], u0: int, v0: int, *, r_px: float, marker_id: int,
                   config: TemplateConfig) -> tuple[float, float, float, float]:
    """(score, u, v, theta) of the best rotated marker template within 2 px of (u0, v0).

    (u0, v0) is a template position (its top-left corner); (u, v) the marker centre [px];
    theta [rad] is refined by a parabola through the scores of the neighbouring headings.
    """
    size, steps, pad = config.size_px, config.heading_steps, 2
    va, ua = max(0, v0 - pad), max(0, u0 - pad)
    patch = img[va:v0 + pad + size, ua:u0 + pad + size]
    scores = np.empty(steps)
    where = []
    for k in range(steps):  # a few dozen small matches, not a loop over pixels
        t = marker_template(size, r_px, theta=2 * math.pi * k / steps, marker_id=marker_id)
        _, score, _, loc = cv2.minMaxLoc(match_template(patch, t))
        scores[k] = score
        where.append(loc)
    k = int(np.argmax(scores))
    a, b, c = scores[k - 1], scores[k], scores[(k + 1) % steps]
    denom = a - 2 * b + c
    frac = 0.5 * (a - c) / denom if abs(denom) > 1e-9 else 0.0
    theta = 2 * math.pi * (k + float(np.clip(frac, -0.5, 0.5))) / steps
    half = (size - 1) / 2.0
    return (float(b), ua + where[k][0] + half, va + where[k][1] + half,
            float(math.remainder(theta, 2 * math.pi)))


def locate_ugv(bgr: NDArray[np.uint8], resolution: float, *, marker_id: int = 0,
               config: TemplateConfig = TemplateConfig()) -> tuple[float, float, float] | None:
    """(x, y, theta) [m, rad] of UGV ``marker_id``, or ``None`` when no match is its.

    The circular marker template (the whole frame) gives candidates: its matches at or above
    ``threshold``, one per robot-sized neighbourhood, the strongest ``MAX_ROBOTS`` + 2 (a
    dark obstacle can match the circle as well as a marker). Of those whose id disc has the
    colour of ``marker_id`` (``marker_colour_id``), the one the rotated marker templates
    match best gives the pose.
    """
    size = config.size_px
    r_px = config.body_radius / resolution
    img = bgr.astype(np.float32)
    # the candidates' search on the grey image: a third of the colour image's cost
    circle = circular_marker_template(size, r_px, marker_id=marker_id, steps=config.heading_steps)
    response = match_template(cv2.cvtColor(img, cv2.COLOR_BGR2GRAY),
                              cv2.cvtColor(circle, cv2.COLOR_BGR2GRAY))
    # Normalised correlation ignores contrast: a faint floor blotch can match the shape.
    b, g, r = cv2.split(bgr)
    low = cv2.min(cv2.min(b, g), r).astype(np.float32)
    response = np.where(window_std(low, size) >= config.min_ugv_contrast, response, -1.0)
    half = (size - 1) / 2.0
    candidates = find_peaks(response, threshold=config.threshold,
                            min_separation=max(2, round(2 * r_px)))[:markers.MAX_ROBOTS + 2]
    matches = [_rotated_match(img, u, v, r_px=r_px, marker_id=marker_id, config=config)
               for u, v, _ in candidates
               if marker_colour_id(bgr, u + half, v + half, r_px) == marker_id]
    if not matches:
        return None
    _, u, v, theta = max(matches)
    x, y = pixel_to_map(u, v, resolution, bgr.shape[0])
    return float(x), float(y), theta
