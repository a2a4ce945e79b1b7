"""Operations on the grid's cells: breadth-first searches, the stall mask, cross morphology.

The searches visit a cell's 4-neighbours in the order of ``stencil.OFFSETS`` and keep their
queues in flat int32 arrays of the grid's size.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ispace_planner.kernels import jit
from ispace_planner.kernels.stencil import OFFSETS, cross


@jit
def flood_fill(occupied: NDArray[np.bool_], seed: tuple[int, int]
               ) -> NDArray[np.bool_]:  # pragma: no cover - compiled
    """Free non-border cells 4-connected to ``seed`` (row, col), seed included, as bool[H, W]."""
    h, w = occupied.shape
    r0, c0 = seed
    out = np.zeros((h, w), np.bool_)
    queue = np.empty(h * w, np.int32)
    out[r0, c0] = True
    queue[0] = r0 * w + c0
    head, tail = 0, 1
    while head < tail:
        a = queue[head]
        head += 1
        i, j = a // w, a % w
        for di, dj in OFFSETS:
            ni, nj = i + di, j + dj
            if 0 < ni < h - 1 and 0 < nj < w - 1 and not out[ni, nj] and not occupied[ni, nj]:
                out[ni, nj] = True
                queue[tail] = ni * w + nj
                tail += 1
    return out


@jit
def steps_from(mask: NDArray[np.bool_], seeds: NDArray[np.bool_]
               ) -> NDArray[np.int32]:  # pragma: no cover - compiled
    """Breadth-first steps within ``mask`` from its cells in ``seeds`` (0 there; -1: none)."""
    h, w = mask.shape
    dist = np.full((h, w), -1, np.int32)
    queue = np.empty(h * w, np.int32)
    tail = 0
    for i in range(h):
        for j in range(w):
            if mask[i, j] and seeds[i, j]:
                dist[i, j] = 0
                queue[tail] = i * w + j
                tail += 1
    head = 0
    while head < tail:
        a = queue[head]
        head += 1
        i, j = a // w, a % w
        for di, dj in OFFSETS:
            ni, nj = i + di, j + dj
            if 0 <= ni < h and 0 <= nj < w and mask[ni, nj] and dist[ni, nj] < 0:
                dist[ni, nj] = dist[i, j] + 1
                queue[tail] = ni * w + nj
                tail += 1
    return dist


@jit
def fallback_keys(key: NDArray[np.float64], resolved: NDArray[np.bool_], *,
                  reachable: NDArray[np.bool_]
                  ) -> tuple[NDArray[np.float64], int]:  # pragma: no cover - compiled
    """The key with reachable unresolved cells ordered below every resolved key.

    Their key decreases with their breadth-first distance to the resolved set (-inf
    elsewhere).

    :returns: (key, number of unresolved reachable cells).
    """
    h, w = key.shape
    out = np.full((h, w), -np.inf)
    kmin = np.inf
    dist = np.full(h * w, -1, np.int32)
    queue = np.empty(h * w, np.int32)
    tail = 0
    for i in range(h):
        for j in range(w):
            if resolved[i, j]:
                out[i, j] = key[i, j]
                if key[i, j] < kmin:
                    kmin = key[i, j]
    for i in range(1, h - 1):
        for j in range(1, w - 1):
            if resolved[i, j]:
                for di, dj in OFFSETS:
                    if reachable[i + di, j + dj] and not resolved[i + di, j + dj]:
                        dist[i * w + j] = 0
                        queue[tail] = i * w + j
                        tail += 1
                        break
    floor = kmin - 1.0
    head = 0
    count = 0
    while head < tail:
        a = queue[head]
        head += 1
        i, j = a // w, a % w
        for di, dj in OFFSETS:
            ni, nj = i + di, j + dj
            b = ni * w + nj
            if reachable[ni, nj] and not resolved[ni, nj] and dist[b] < 0:
                dist[b] = dist[a] + 1
                out[ni, nj] = floor - 1e-3 * dist[b]
                queue[tail] = b
                tail += 1
                count += 1
    return out, count


@jit
def stall_mask(key: NDArray[np.float64], reachable: NDArray[np.bool_], *,
               goal: tuple[int, int]) -> NDArray[np.bool_]:  # pragma: no cover - compiled
    """Reachable non-goal cells without a strictly higher 4-neighbour."""
    h, w = key.shape
    gr, gc = goal
    out = np.zeros((h, w), np.bool_)
    for i in range(1, h - 1):
        for j in range(1, w - 1):
            if reachable[i, j] and not (i == gr and j == gc):
                up, down, left, right = cross(key, i, j)
                if not max(max(up, down), max(left, right)) > key[i, j]:
                    out[i, j] = True
    return out


@jit
def keep_climbing(log_u: NDArray[np.float64], resolved: NDArray[np.bool_], *,
                  goal: tuple[int, int]) -> int:  # pragma: no cover - compiled
    """Drop, in place, every resolved cell without a strictly higher resolved 4-neighbour.

    The goal excepted; repeated for the cells that lose their higher neighbour, so that
    every resolved cell starts a strictly increasing resolved chain to the goal.

    :returns: number of cells dropped.
    """
    h, w = log_u.shape
    gr, gc = goal
    n = h * w
    queue = np.empty(n, np.int32)
    inq = np.zeros(n, np.uint8)
    tail = 0
    for i in range(1, h - 1):
        for j in range(1, w - 1):
            if resolved[i, j]:
                queue[tail] = i * w + j
                inq[i * w + j] = 1
                tail += 1
    head = 0
    dropped = 0
    while head < tail:
        a = queue[head % n]
        head += 1
        inq[a] = 0
        i, j = a // w, a % w
        if not resolved[i, j] or (i == gr and j == gc):
            continue
        k = log_u[i, j]
        up = False
        for di, dj in OFFSETS:
            if resolved[i + di, j + dj] and log_u[i + di, j + dj] > k:
                up = True
                break
        if up:
            continue
        resolved[i, j] = False
        dropped += 1
        for di, dj in OFFSETS:
            b = (i + di) * w + j + dj
            if resolved[i + di, j + dj] and not inq[b]:
                inq[b] = 1
                queue[tail % n] = b
                tail += 1
    return dropped


@jit
def erode_cross(mask: NDArray[np.bool_]) -> NDArray[np.bool_]:  # pragma: no cover - compiled
    """Cells of bool[H, W] ``mask`` whose 4 neighbours are in it too (border cells False)."""
    h, w = mask.shape
    out = np.zeros((h, w), np.bool_)
    for i in range(1, h - 1):
        for j in range(1, w - 1):
            up, down, left, right = cross(mask, i, j)
            out[i, j] = mask[i, j] and up and down and left and right
    return out


@jit
def dilate_cross(mask: NDArray[np.bool_]) -> NDArray[np.bool_]:  # pragma: no cover - compiled
    """Cells of bool[H, W] ``mask`` or 4-adjacent to it (binary dilation by the cross)."""
    h, w = mask.shape
    out: NDArray[np.bool_] = mask.copy()
    for i in range(h):
        for j in range(w):
            if mask[i, j]:
                for di, dj in OFFSETS:
                    ni, nj = i + di, j + dj
                    if 0 <= ni < h and 0 <= nj < w:
                        out[ni, nj] = True
    return out
