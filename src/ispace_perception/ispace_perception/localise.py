"""Pose and id of every UGV in the overhead image, from its top marker (no ROS imports).

The marker (``ispace_common.markers``): a dark body disc of radius R with, on its heading
axis, a coloured id disc behind the centre and a white heading disc ahead of it.

Method, per frame (BGR, top row first):

1. ``low`` = min and ``value`` = max over B, G, R. A grey-level closing of each with a
   square of side ``closing_size`` R erases every dark feature narrower than the square,
   so it estimates the local floor level; a pixel is *dark* where it is below
   ``dark_ratio`` times that. Bodies (19 px across) are dark; obstacles, which are wider
   than the square, are not (their closing is their own colour), whatever the light.
2. Connected dark components whose size fits a body (bounding box, area) are candidates,
   from both images: in ``low`` the id disc is as dark as the body (one blob), in
   ``value`` a saturated obstacle is bright, so a body touching one stays apart.
3. In the filled disc the heading disc is the *white* part (min over B, G, R well above
   the body's) and the id disc the *coloured* part (max - min well above the body's).
   Soft weights in [0, 1] between the body's level and the disc's peak give sub-pixel
   centroids with ``cv2.moments``. Heading = direction id -> heading centroid.
4. Position: the centroid of the body disc, with the anti-aliased rim weighted by its
   darkness in ``value`` (a coloured obstacle next to the body does not count); it must
   agree with the centre implied by the two discs (``markers.CENTRE_FRACTION``) within
   ``max_centre_mismatch`` R, else the candidate is rejected (a dark obstacle corner next
   to a white or coloured patch is not a robot).
5. Id: the hue of the coloured disc's mean colour, the nearest of the palette's hues
   (``markers.MARKER_PALETTE_BGR``), rejected when farther than ``max_hue_error``.

A candidate scoring below ``min_score`` is dropped; a marker id seen twice keeps the
candidate with the higher score.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
from cv2.typing import MatLike
from ispace_common.geometry import pixel_to_map
from numpy.typing import NDArray

from ispace_common import markers


@dataclass(frozen=True, kw_only=True)
class MarkerConfig:
    """Parameters of ``detect_robots``.

    :param body_radius: R, the marker's body radius [m].
    :param dark_ratio: a body pixel's brightness is below this fraction of the floor's.
    :param closing_size: side of the closing square [R]; must exceed the body (2 R) and be
        less than the narrowest dark obstacle.
    :param min_disc_contrast: least height of the heading and id discs above the body, in
        min-channel and saturation grey levels.
    :param max_centre_mismatch: allowed distance between the body centroid and the centre
        implied by the discs [R].
    :param max_hue_error: largest hue distance from the nearest palette colour [deg].
    :param min_score: least score of a detection (README.md gives the scores of true markers
        and of false candidates).
    """

    body_radius: float = 0.12  # [m]
    dark_ratio: float = 0.65
    closing_size: float = 1.7  # [R]
    min_disc_contrast: float = 25.0  # [grey levels]
    max_centre_mismatch: float = 0.3  # [R]
    max_hue_error: float = 25.0  # [deg]
    min_score: float = 0.4

    def __post_init__(self) -> None:
        if not self.body_radius > 0:
            raise ValueError(f'body_radius must be > 0, got {self.body_radius}')
        if not 0 < self.dark_ratio < 1:
            raise ValueError(f'dark_ratio must be in (0, 1), got {self.dark_ratio}')
        if not self.closing_size > 1.42:
            raise ValueError(f'closing_size must exceed sqrt(2) (R), got {self.closing_size}')


@dataclass(frozen=True, kw_only=True)
class RobotDetection:
    """One marker found in the image.

    :param x: map x of the robot centre [m]; ``y`` likewise.
    :param theta: heading in frame map [rad], counter-clockwise from +x.
    :param u: image column of the centre [px]; ``v`` its row.
    :param score: 0 to 1, how well the marker fits (disc contrast and centre agreement).
    """

    marker_id: int
    x: float
    y: float
    theta: float
    u: float
    v: float
    score: float


def _hue_deg(bgr: NDArray[np.floating[Any]]) -> float:
    """Hue [deg, 0-360) of one BGR colour (float, any scale)."""
    b, g, r = (float(c) for c in bgr)
    hi, lo = max(b, g, r), min(b, g, r)
    if hi - lo <= 1e-9:
        return 0.0
    if hi == r:
        h = (g - b) / (hi - lo) % 6.0
    elif hi == g:
        h = (b - r) / (hi - lo) + 2.0
    else:
        h = (r - g) / (hi - lo) + 4.0
    return 60.0 * h


def percentile(values: NDArray[np.float32], q: float) -> float:
    """``np.percentile(values, q)`` of a 1-D float32 array, to the bit, without its overhead.

    Linear interpolation between the two order statistics around ``(n - 1) q / 100``,
    computed as numpy computes it (float32 values, a Python float weight).
    """
    n = values.size
    virtual = (n - 1) * (q / 100)
    if virtual >= n - 1:
        return float(values.max())
    i = math.floor(virtual)
    gamma = virtual - i
    part = np.partition(values, (i, i + 1))
    a, b = part[i], part[i + 1]
    diff = b - a
    return float(b - diff * (1 - gamma) if gamma >= 0.5 else a + diff * gamma)


def median(values: NDArray[np.float32]) -> float:
    """``np.median(values)`` of a 1-D float32 array without NaN, to the bit."""
    n = values.size
    half = n // 2
    if n % 2:
        return float(np.partition(values, half)[half])
    part = np.partition(values, (half - 1, half))
    return float((part[half - 1] + part[half]) / np.float32(2))


ID_WEIGHT = 0.2  # weight of the id -> centre direction in the heading

PALETTE_HUES_DEG: tuple[float, ...] = tuple(
    _hue_deg(np.asarray(c, float)) for c in markers.MARKER_PALETTE_BGR
)


def classify_hue(hue_deg: float, max_error_deg: float) -> int | None:
    """The palette index of the nearest hue, or ``None`` when it is farther than allowed."""
    diffs = [abs((hue_deg - h + 180.0) % 360.0 - 180.0) for h in PALETTE_HUES_DEG]
    best = int(np.argmin(diffs))
    return best if diffs[best] <= max_error_deg else None


def _weighted_centroid(weight: NDArray[np.float32]) -> tuple[float, float, float] | None:
    """(u, v, mass) of a weight image, or None when it is empty."""
    m = cv2.moments(weight)
    if m['m00'] <= 1e-6:
        return None
    return m['m10'] / m['m00'], m['m01'] / m['m00'], m['m00']


def detect_robots(bgr: NDArray[np.uint8], resolution: float, *,
                  config: MarkerConfig = MarkerConfig()) -> list[RobotDetection]:
    """Every UGV marker in a BGR image, at most one per marker id, sorted by id.

    :param resolution: metres per pixel (G_D); the map origin is the image's bottom-left
        corner (``ispace_common.geometry.pixel_to_map``).
    """
    if bgr.ndim != 3 or bgr.shape[2] != 3:
        raise ValueError(f'detect_robots needs a BGR (H, W, 3) image, got {bgr.shape}')
    r_px = config.body_radius / resolution
    b, g, r = cv2.split(bgr)
    value = cv2.max(cv2.max(b, g), r)
    low = cv2.min(cv2.min(b, g), r)
    side = max(3, math.ceil(config.closing_size * r_px) | 1)
    square = cv2.getStructuringElement(cv2.MORPH_RECT, (side, side))
    floor = cv2.morphologyEx(low, cv2.MORPH_CLOSE, square)
    floor_v = cv2.morphologyEx(value, cv2.MORPH_CLOSE, square)
    frame = _Frame(bgr, value, low, floor, floor_v, r_px, resolution, config)
    # Candidates from two darkness images. In the min channel the id disc is as dark as
    # the body, so body and disc are one blob; but a saturated obstacle (red, orange, blue)
    # is dark there too, and a body touching one merges with it. In the max channel every
    # coloured obstacle is bright, so a touching body stays a blob of its own.
    centres: list[tuple[float, float]] = []
    for image, level in ((low, floor), (value, floor_v)):
        dark = image.astype(np.float32) < config.dark_ratio * level.astype(np.float32)
        # BBDT labels as the default (Spaghetti) does, in less than half its time here.
        _count, _labels, stats, _ = cv2.connectedComponentsWithStatsWithAlgorithm(
            dark.view(np.uint8), 8, cv2.CV_32S, cv2.CCL_BBDT)
        sides, area = stats[1:, 2:4], stats[1:, 4]
        fits = (((1.4 * r_px <= sides) & (sides <= 2.6 * r_px)).all(axis=1)
                & (area >= 0.4 * math.pi * r_px**2))
        for x0, y0, w, h, _area in stats[1:][fits].tolist():
            c = (x0 + 0.5 * (w - 1), y0 + 0.5 * (h - 1))
            if all(math.hypot(c[0] - u, c[1] - v) > 0.5 * r_px for u, v in centres):
                centres.append(c)
    best: dict[int, RobotDetection] = {}
    for u0, v0 in centres:
        det = frame.measure(u0, v0)
        if det is not None and det.score < config.min_score:
            continue
        if det is not None and (det.marker_id not in best
                                or det.score > best[det.marker_id].score):
            best[det.marker_id] = det
    return [best[k] for k in sorted(best)]


@dataclass
class _Frame:
    """The per-frame images ``detect_robots`` shares among its candidates."""

    bgr: NDArray[np.uint8]
    value: MatLike  # max over channels (uint8)
    low: MatLike  # min over channels (uint8)
    floor: MatLike  # closing of ``low``: the local floor level (uint8)
    floor_v: MatLike  # closing of ``value``: the floor level in the max channel (uint8)
    r_px: float  # body radius [px]
    resolution: float  # [m/px]
    config: MarkerConfig

    def measure(self, u0: float, v0: float) -> RobotDetection | None:
        """The marker near (u0, v0) [px], or None when the candidate is not one."""
        p = self._crop(u0, v0)
        body = self._body(p, u0, v0)
        if body is None:
            return None
        cu, cv, body_lo, darkness = body
        discs = self._discs(p, cu, cv, body_lo, darkness)
        if discs is None:
            return None
        hd, idc, w_col, sep, mismatch = discs
        # Id from the hue of the coloured disc's mean colour (weighted).
        roi = self.bgr[p.va:p.vb, p.ua:p.ub].astype(np.float32)
        wsum = float(w_col.sum())
        mean_bgr = (roi * w_col[..., None]).reshape(-1, 3).sum(axis=0) / wsum
        marker_id = classify_hue(_hue_deg(mean_bgr), self.config.max_hue_error)
        if marker_id is None:
            return None
        x, y = pixel_to_map(cu, cv, self.resolution, self.bgr.shape[0])
        # Heading: mostly centre -> heading disc (the white disc's centroid is the sharpest),
        # a little id -> centre, weighted by their inverse error variances (README.md).
        # Image rows grow downwards, map y upwards.
        ua, va = p.ua, p.va
        hu, hv = hd[0] + ua - cu, hd[1] + va - cv
        iu, iv = cu - idc[0] - ua, cv - idc[1] - va
        hn, inorm = max(math.hypot(hu, hv), 1e-9), max(math.hypot(iu, iv), 1e-9)
        theta = math.atan2(-(hv / hn + ID_WEIGHT * iv / inorm), hu / hn + ID_WEIGHT * iu / inorm)
        expected_sep = (markers.HEADING_OFFSET - markers.ID_OFFSET) * self.r_px
        score = (1.0 - mismatch / self.config.max_centre_mismatch) * min(1.0, sep / expected_sep)
        return RobotDetection(marker_id=marker_id, x=float(x), y=float(y), theta=theta,
                              u=float(cu), v=float(cv), score=float(max(0.0, min(1.0, score))))

    def _crop(self, u0: float, v0: float) -> _Patch:
        """The float images of the window around candidate (u0, v0) [px]."""
        half = math.ceil(1.5 * self.r_px) + 1
        ua, va = max(0, int(u0) - half), max(0, int(v0) - half)
        ub = min(self.bgr.shape[1], int(u0) + half + 2)
        vb = min(self.bgr.shape[0], int(v0) + half + 2)
        lo = self.low[va:vb, ua:ub].astype(np.float32)
        val = self.value[va:vb, ua:ub].astype(np.float32)
        uu = np.arange(ua, ub, dtype=np.float32)[None, :]  # broadcast against vv
        vv = np.arange(va, vb, dtype=np.float32)[:, None]
        return _Patch(ua=ua, va=va, ub=ub, vb=vb, lo=lo, val=val, sat=val - lo, uu=uu, vv=vv)

    def _body(self, p: _Patch, u0: float, v0: float
              ) -> tuple[float, float, float, NDArray[np.float32]] | None:
        """(centre u, v [px], body level in the min channel, rim darkness), or None."""
        r_px, cfg = self.r_px, self.config
        fl = self.floor[p.va:p.vb, p.ua:p.ub].astype(np.float32)
        # Body level: the darkest 40 % of the pixels in the inner disc (body and id disc).
        cu, cv = u0, v0
        dist2 = (p.uu - cu) ** 2 + (p.vv - cv) ** 2
        inner = dist2 <= (0.85 * r_px) ** 2
        if inner.sum() < 10:
            return None
        body_lo = percentile(p.lo[inner], 20)
        floor_lo = median(fl[inner])
        if floor_lo - body_lo < cfg.min_disc_contrast:
            return None
        # The body's darkness in the max channel: a coloured obstacle next to the body is
        # bright there, so it neither pulls the centroid nor darkens the ring.
        fv = self.floor_v[p.va:p.vb, p.ua:p.ub].astype(np.float32)
        body_v = percentile(p.val[inner], 20)
        floor_v = median(fv[inner])
        if floor_v - body_v < cfg.min_disc_contrast:
            return None
        darkness = np.clip((floor_v - p.val) / (floor_v - body_v), 0.0, 1.0)
        # Position: the disc of known radius, its inside set to 1 (the white heading disc
        # is part of the robot), its rim weighted by darkness; two fixed-point steps.
        for _ in range(3):
            dist2 = (p.uu - cu) ** 2 + (p.vv - cv) ** 2
            weight = np.where(dist2 <= (0.85 * r_px) ** 2, 1.0,
                              np.where(dist2 <= (1.3 * r_px) ** 2, darkness, 0.0))
            c = _weighted_centroid(weight.astype(np.float32))
            if c is None:
                return None
            cu, cv = c[0] + p.ua, c[1] + p.va
        return cu, cv, body_lo, darkness

    def _discs(self, p: _Patch, cu: float, cv: float, body_lo: float,
               darkness: NDArray[np.float32]) -> _Discs | None:
        """The heading and id discs inside the body centred at (cu, cv), or None."""
        r_px, cfg = self.r_px, self.config
        dist2 = (p.uu - cu) ** 2 + (p.vv - cv) ** 2
        inner = dist2 <= (0.88 * r_px) ** 2
        if inner.sum() < 10:
            return None
        white_peak = float(p.lo[inner].max())
        body_sat = percentile(p.sat[inner], 30)
        sat_peak = float(p.sat[inner].max())
        if white_peak - body_lo < cfg.min_disc_contrast:
            return None
        if sat_peak - body_sat < cfg.min_disc_contrast:
            return None
        # White: min channel high. Coloured: saturated and not white.
        w_white = np.clip((p.lo - body_lo) / (white_peak - body_lo), 0.0, 1.0)
        w_white = np.where(inner, np.clip(2.0 * w_white - 0.5, 0.0, 1.0), 0.0)
        w_col = np.clip((p.sat - body_sat) / (sat_peak - body_sat), 0.0, 1.0) * (1.0 - w_white)
        w_col = np.where(inner, w_col, 0.0)
        hd = _weighted_centroid(w_white.astype(np.float32))
        idc = _weighted_centroid(w_col.astype(np.float32))
        if hd is None or idc is None:
            return None
        du, dv = hd[0] - idc[0], hd[1] - idc[1]
        sep = math.hypot(du, dv)
        expected_sep = (markers.HEADING_OFFSET - markers.ID_OFFSET) * r_px
        if not 0.6 * expected_sep <= sep <= 1.4 * expected_sep:
            return None
        mu = idc[0] + p.ua + markers.CENTRE_FRACTION * du
        mv = idc[1] + p.va + markers.CENTRE_FRACTION * dv
        mismatch = math.hypot(mu - cu, mv - cv) / r_px
        if mismatch > cfg.max_centre_mismatch:
            return None
        # Darkness check of the ring between the discs and the rim.
        ring = (dist2 <= (0.98 * r_px) ** 2) & (w_white < 0.1) & (w_col < 0.3)
        if ring.sum() < 0.2 * math.pi * r_px**2 or float(darkness[ring].mean()) < 0.5:
            return None
        return hd, idc, w_col, sep, mismatch


# (heading disc centroid, id disc centroid, id disc weights, their separation [px], centre
# mismatch [R]); the centroids are (u, v, mass) in the window's pixels.
_Discs = tuple[tuple[float, float, float], tuple[float, float, float], 'NDArray[np.float32]',
               float, float]


@dataclass
class _Patch:
    """The window around one candidate: its corner and extent [px] and float32 images."""

    ua: int
    va: int
    ub: int
    vb: int
    lo: NDArray[np.float32]  # min over channels
    val: NDArray[np.float32]  # max over channels
    sat: NDArray[np.float32]  # max - min: saturation
    uu: NDArray[np.float32]  # pixel columns, (1, w)
    vv: NDArray[np.float32]  # pixel rows, (h, 1)
