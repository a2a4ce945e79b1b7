"""Grid maps for tests and benchmarks (seeded mazes, random obstacles) and a Moving AI reader."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from numpy.typing import NDArray


def random_obstacles(h: int, w: int, *, count: int, seed: int) -> NDArray[np.bool_]:
    """``count`` random filled rectangles and 1-px outlines (closed and broken) on h x w."""
    rng = np.random.default_rng(seed)
    occ = np.zeros((h, w), bool)
    for _ in range(count):
        r, c = rng.integers(0, h), rng.integers(0, w)
        dh, dw = rng.integers(2, h // 4), rng.integers(2, w // 4)
        kind = rng.integers(3)
        if kind == 0:
            occ[r:r + dh, c:c + dw] = True
        else:
            box = np.zeros_like(occ)
            box[r:r + dh, c:c + dw] = True
            inner = np.zeros_like(occ)
            inner[r + 1:r + dh - 1, c + 1:c + dw - 1] = True
            edge = box & ~inner
            if kind == 2:  # broken outline
                edge[r:r + dh, c + dw // 2:c + dw // 2 + 2] = False
            occ |= edge
    return occ


def maze(cells: int, corridor: int, *, seed: int) -> NDArray[np.bool_]:
    """A perfect maze (depth-first backtracker) of ``cells`` x ``cells`` rooms, 1-px walls."""
    rng = np.random.default_rng(seed)
    pitch = corridor + 1
    n = cells * pitch + 1
    occ = np.ones((n, n), bool)
    seen = np.zeros((cells, cells), bool)
    stack = [(0, 0)]
    seen[0, 0] = True
    while stack:
        r, c = stack[-1]
        occ[1 + r * pitch:1 + r * pitch + corridor, 1 + c * pitch:1 + c * pitch + corridor] = False
        nbrs = [(r + dr, c + dc) for dr, dc in ((0, 1), (1, 0), (0, -1), (-1, 0))
                if 0 <= r + dr < cells and 0 <= c + dc < cells and not seen[r + dr, c + dc]]
        if not nbrs:
            stack.pop()
            continue
        nr, nc = nbrs[rng.integers(len(nbrs))]
        seen[nr, nc] = True
        r0, c0 = 1 + min(r, nr) * pitch, 1 + min(c, nc) * pitch
        if nr != r:
            occ[r0:r0 + pitch + corridor, c0:c0 + corridor] = False
        else:
            occ[r0:r0 + corridor, c0:c0 + pitch + corridor] = False
        stack.append((nr, nc))
    return occ


def load_map(path: Path) -> NDArray[np.bool_]:
    """A Moving AI .map as bool[H + 2, W + 2] occupied ('.', 'G', 'S' are free).

    The map is framed by one occupied cell on each side (the solver's border is an obstacle,
    and the maps have free border cells), so its cell (y, x) is array cell (y + 1, x + 1).
    """
    lines = path.read_text().splitlines()
    h = int(lines[1].split()[1])
    rows = [np.frombuffer(line.encode(), dtype=np.uint8) for line in lines[4:4 + h]]
    grid = np.stack(rows)
    free = np.isin(grid, np.frombuffer(b'.GS', dtype=np.uint8))
    return np.pad(~free, 1, constant_values=True)


def load_scenarios(path: Path) -> list[tuple[tuple[int, int], tuple[int, int], float]]:
    """(start (row, col), goal (row, col), optimal length) per scenario, in load_map's frame."""
    out = []
    for line in path.read_text().splitlines()[1:]:
        f = line.split('\t')
        if len(f) < 9:
            continue
        sx, sy, gx, gy = (int(v) for v in f[4:8])
        out.append(((sy + 1, sx + 1), (gy + 1, gx + 1), float(f[8])))
    return out
