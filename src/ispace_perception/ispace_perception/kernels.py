"""Compiled (numba) per-pixel kernels of perception (no ROS).

The filters are OpenCV's; what follows them touches every pixel of every channel a few
times with a decision each, which numpy would do in a dozen whole-image passes. Each kernel
is compiled once and cached in ``__pycache__`` (``cache=True``); :func:`warm_up` loads or
compiles them for the argument types perception passes.
"""

from __future__ import annotations

import numba
import numpy as np
from numpy.typing import NDArray

jit = numba.njit(cache=True, nogil=True)


@jit
def strong_zero_crossings(log: NDArray[np.float32], gx: NDArray[np.float32],
                          gy: NDArray[np.float32], contrast: float,
                          out: NDArray[np.bool_]) -> NDArray[np.bool_]:  # pragma: no cover
    """Edge pixels of (H, W, C) LoG and gradient images, any channel, into ``out`` (H, W).

    A pixel of a channel is an edge when its gradient magnitude (float32, as
    ``cv2.magnitude``) is at least ``contrast`` and the LoG changes sign towards a
    4-neighbour of which it is the nearer to zero (on a tie the left or upper pixel of the
    pair): ``edges.zero_crossings`` per pixel, rather than per pair.
    """
    h, w, c = log.shape
    zeta = np.float32(contrast)
    for v in range(h):
        for u in range(w):
            hit = False
            for k in range(c):
                x = gx[v, u, k]
                y = gy[v, u, k]
                if not np.sqrt(x * x + y * y) >= zeta:
                    continue
                a = log[v, u, k]
                positive = a > 0
                mag = abs(a)
                if u + 1 < w:
                    b = log[v, u + 1, k]
                    if (b > 0) != positive and mag <= abs(b):
                        hit = True
                        break
                if u > 0:
                    b = log[v, u - 1, k]
                    if (b > 0) != positive and abs(b) > mag:
                        hit = True
                        break
                if v + 1 < h:
                    b = log[v + 1, u, k]
                    if (b > 0) != positive and mag <= abs(b):
                        hit = True
                        break
                if v > 0:
                    b = log[v - 1, u, k]
                    if (b > 0) != positive and abs(b) > mag:
                        hit = True
                        break
            out[v, u] = hit
    return out


def warm_up() -> None:
    """Compile (or load from numba's cache) the kernels now, not on the first frame."""
    plane = np.zeros((2, 2, 1), np.float32)
    strong_zero_crossings(plane, plane, plane, 1.0, np.zeros((2, 2), np.bool_))
