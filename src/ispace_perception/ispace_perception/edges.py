"""The paper's two-branch edge detector (Sec. III.A, Fig. 6), with OpenCV filters (no ROS).

Branch one convolves the image with a circularly symmetric Laplacian of Gaussian (eq. 3,
4); its zero crossings are the candidate edges. Branch two is the Gaussian-gradient
magnitude (eq. 5), the edge's contrast. An edge pixel is a zero crossing whose contrast is
at least ``contrast`` (the paper's zeta).

Both kernels are sampled from eq. (3) on a ``ksize`` x ``ksize`` support (the paper's 7 x 7
at the default ``sigma`` = 1 px). Because d2G/dx2 = g''(x) g(y), the 2-D LoG is applied
exactly as the sum of two separable filters, and the gradient as two separable
first-derivative filters. The 1-D kernels are normalised so that the filters answer in
physical units of the image:

- the smoothing kernel sums to 1;
- the derivative kernel gives slope 1 on a unit ramp, so the contrast is in grey levels
  per pixel (a step of height ``h`` grey levels peaks at ``h / (sigma * sqrt(2 pi))``:
  about 0.4 ``h`` at ``sigma`` = 1);
- the second-derivative kernel sums to 0 (a flat image has no response) and gives 1 on
  x^2 / 2.

Grey levels are those of a uint8 image (0 to 255); a float image is read on the same
scale (multiply a [0, 1] image by 255 first).

Each zero crossing is a sign change of the LoG between 4-neighbours; of the two pixels the
one with the smaller ``|LoG|`` (the one nearer the zero) is marked, so the edge lies within
half a pixel of the true crossing.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass
from functools import lru_cache
from typing import Any, cast

import cv2
import numpy as np
from numpy.typing import NDArray

from ispace_perception.kernels import strong_zero_crossings

DEFAULT_SIGMA = 1.0  # [px] Gaussian scale; with ksize 7 this is the paper's kernel
DEFAULT_CONTRAST = 8.0  # [grey levels / px] zeta (see README.md, "Detector parameters")
CHANNEL_MODES = ('max', 'gray')


@dataclass(frozen=True, kw_only=True)
class EdgeConfig:
    """Parameters of ``detect_edges``.

    :param sigma: Gaussian scale [px].
    :param contrast: zeta, the least Gaussian-gradient magnitude of an edge [grey levels/px].
    :param ksize: kernel support [px], odd; 0 = the smallest odd size >= 6 sigma + 1
        (7 at sigma = 1, the paper's kernel).
    :param channels: for colour images: 'max' detects on each of B, G, R and keeps an edge
        found in any channel (so an obstacle of another hue but the floor's luminance still
        has edges), 'gray' detects on the luminance only.
    """

    sigma: float = DEFAULT_SIGMA
    contrast: float = DEFAULT_CONTRAST
    ksize: int = 0
    channels: str = 'max'

    def __post_init__(self) -> None:
        if not self.sigma > 0:
            raise ValueError(f'sigma must be > 0, got {self.sigma}')
        if not self.contrast >= 0:
            raise ValueError(f'contrast must be >= 0, got {self.contrast}')
        if self.ksize and (self.ksize < 3 or self.ksize % 2 == 0):
            raise ValueError(f'ksize must be odd and >= 3 (or 0), got {self.ksize}')
        if self.channels not in CHANNEL_MODES:
            raise ValueError(f'channels must be one of {CHANNEL_MODES}, got {self.channels!r}')


def kernel_size(sigma: float, ksize: int = 0) -> int:
    """The kernel support [px]: ``ksize`` if given, else the smallest odd >= 6 sigma + 1."""
    if ksize:
        return int(ksize)
    return 2 * max(1, math.ceil(3.0 * sigma - 1e-9)) + 1


@lru_cache(maxsize=32)
def gaussian_kernels(
    sigma: float, ksize: int = 0
) -> tuple[NDArray[np.float32], NDArray[np.float32], NDArray[np.float32]]:
    """1-D sampled kernels (g, g', g'') of eq. (3) for separable filtering.

    :returns: smoothing (sums to 1), first derivative (slope 1 on a ramp), second
        derivative (sums to 0, 1 on x^2 / 2), each of length ``kernel_size``.
    """
    n = kernel_size(sigma, ksize)
    x = np.arange(n, dtype=np.float64) - (n - 1) / 2.0
    g = np.exp(-(x**2) / (2.0 * sigma**2))
    g /= g.sum()
    d1 = -x / sigma**2 * g
    # cv2 filters correlate: sum_k k(x) I(i + x); on I = x the response is sum(x k(x)).
    d1 /= float(np.sum(x * d1))
    d2 = (x**2 / sigma**4 - 1.0 / sigma**2) * g
    d2 -= d2.mean()  # exactly zero-sum after sampling
    d2 /= float(np.sum(x**2 / 2.0 * d2))
    return g.astype(np.float32), d1.astype(np.float32), d2.astype(np.float32)


def _as_float(image: NDArray[Any]) -> NDArray[np.float32]:
    if image.dtype == np.float32:
        return image
    return image.astype(np.float32)


def laplacian_of_gaussian(image: NDArray[Any], *, sigma: float = DEFAULT_SIGMA,
                          ksize: int = 0) -> NDArray[np.float32]:
    """I convolved with the LoG of eq. (4) [grey levels / px^2]; any number of channels."""
    g, _, d2 = gaussian_kernels(float(sigma), int(ksize))
    src = _as_float(image)
    border = cv2.BORDER_REPLICATE
    lxx = cv2.sepFilter2D(src, cv2.CV_32F, d2, g, borderType=border)
    lyy = cv2.sepFilter2D(src, cv2.CV_32F, g, d2, borderType=border)
    return lxx + lyy


def gradient_magnitude(image: NDArray[Any], *, sigma: float = DEFAULT_SIGMA,
                       ksize: int = 0) -> NDArray[np.float32]:
    """|I convolved with the gradient of eq. (3)| (eq. 5) [grey levels / px]."""
    g, d1, _ = gaussian_kernels(float(sigma), int(ksize))
    src = _as_float(image)
    border = cv2.BORDER_REPLICATE
    gx = cv2.sepFilter2D(src, cv2.CV_32F, d1, g, borderType=border)
    gy = cv2.sepFilter2D(src, cv2.CV_32F, g, d1, borderType=border)
    return cast('NDArray[np.float32]', cv2.magnitude(gx, gy))  # CV_32F in, CV_32F out


def zero_crossings(log: NDArray[np.floating[Any]]) -> NDArray[np.bool_]:
    """Pixels where ``log`` changes sign towards a 4-neighbour, the nearer-to-zero of each pair.

    Works on (H, W) or (H, W, C) arrays (channels independently).
    """
    pos = log > 0
    mag = np.abs(log)
    out = np.zeros(log.shape, dtype=bool)
    # Horizontal pairs (v, u) - (v, u + 1).
    change = pos[:, 1:] != pos[:, :-1]
    left_nearer = mag[:, :-1] <= mag[:, 1:]
    out[:, :-1] |= change & left_nearer
    out[:, 1:] |= change & ~left_nearer
    # Vertical pairs (v, u) - (v + 1, u).
    change = pos[1:] != pos[:-1]
    top_nearer = mag[:-1] <= mag[1:]
    out[:-1] |= change & top_nearer
    out[1:] |= change & ~top_nearer
    return out


def detect_edges(gray: NDArray[Any], *, sigma: float = DEFAULT_SIGMA,
                 contrast: float = DEFAULT_CONTRAST, ksize: int = 0) -> NDArray[np.bool_]:
    """The edge map E of eq. (2): LoG zero crossings with contrast >= zeta (Fig. 6).

    :param gray: (H, W) grey image, uint8 or float on the 0-255 scale. An (H, W, C) array
        is filtered channel by channel and an edge in any channel is kept (see
        ``detect_edges_bgr``).
    :param sigma: Gaussian scale [px].
    :param contrast: zeta [grey levels / px].
    :param ksize: kernel support [px] (0: 7 at sigma = 1).
    :returns: bool (H, W), True on edge pixels, image rows top first.
    """
    image = np.asarray(gray)
    if image.ndim not in (2, 3) or image.size == 0:
        raise ValueError(f'detect_edges needs an (H, W) or (H, W, C) image, got {image.shape}')
    if image.ndim == 2:
        image = image[:, :, None]
    if image.dtype != np.uint8:  # OpenCV filters uint8 to float32 directly
        image = _as_float(image)
    g, d1, d2 = gaussian_kernels(float(sigma), int(ksize))
    out = np.empty(image.shape[:2], np.bool_)
    # OpenCV filters up to 4 interleaved channels in one call: what a pixel gives is the same
    # as for the channel alone.
    for k in range(0, image.shape[2], 4):
        planes = np.ascontiguousarray(image[:, :, k:k + 4])
        log, gx, gy = _scratch(planes.shape)
        _filter(planes, d2, g, log)  # as laplacian_of_gaussian: lxx + lyy
        np.add(log, _filter(planes, g, d2, gx), out=log)
        _filter(planes, d1, g, gx)  # as gradient_magnitude
        _filter(planes, g, d1, gy)
        found = strong_zero_crossings(log, gx, gy, float(contrast), np.empty_like(out))
        out = found if k == 0 else out | found
    return out


def _filter(image: NDArray[Any], kx: NDArray[np.float32], ky: NDArray[np.float32],
            dst: NDArray[np.float32]) -> NDArray[np.float32]:
    """``image`` (H, W, C) filtered by ``kx`` along rows and ``ky`` along columns into ``dst``."""
    src, into = (image[:, :, 0], dst[:, :, 0]) if image.shape[2] == 1 else (image, dst)
    cv2.sepFilter2D(src, cv2.CV_32F, kx, ky, dst=into, borderType=cv2.BORDER_REPLICATE)
    return dst


_SCRATCH = threading.local()


def _scratch(shape: tuple[int, ...]) -> tuple[NDArray[np.float32], ...]:
    """Three float32 (H, W, C) work images of this thread, reused from frame to frame.

    Fresh images of a frame's size are allocated and mapped anew each time, a page fault per
    4 KB touched: that cost as much as the filters themselves.
    """
    held: tuple[NDArray[np.float32], ...] | None = getattr(_SCRATCH, 'images', None)
    if held is None or held[0].shape != shape:
        held = tuple(np.empty(shape, np.float32) for _ in range(3))
        _SCRATCH.images = held
    return held


def detect_edges_bgr(bgr: NDArray[Any], config: EdgeConfig = EdgeConfig()) -> NDArray[np.bool_]:
    """``detect_edges`` of a BGR (or grey) image with ``config``.

    With ``channels='max'`` each of B, G, R is filtered and an edge in any one is kept: a
    yellow obstacle on a beige floor has almost the floor's luminance but a blue channel
    140 grey levels below it.
    """
    image = np.asarray(bgr)
    if image.ndim == 3 and config.channels == 'gray':
        image = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    return detect_edges(image, sigma=config.sigma, contrast=config.contrast, ksize=config.ksize)
