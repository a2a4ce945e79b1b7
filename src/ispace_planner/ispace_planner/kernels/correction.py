"""The warm correction of a previous field: its problem, its update and the final check.

``ispace_planner.warm`` drives them: ``correction_domain`` sets up A d = r for the change
d = u_new - u_old in units of U_c, ``apply_correction`` adds the solved d to the old field
in log form, and ``refresh_cells`` checks the moved cells and recomputes their directions.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ispace_planner.kernels import jit
from ispace_planner.kernels.log_field import cell_residual, set_unit_gradient
from ispace_planner.kernels.stencil import cross


@jit
def correction_domain(log_u: NDArray[np.float64], scaled: NDArray[np.float64], *,
                      reach: NDArray[np.bool_], changed: NDArray[np.bool_],
                      goal: tuple[int, int], top: float, span: float, depth: float
                      ) -> tuple[NDArray[np.bool_], NDArray[np.float64], int, int, int, int
                                 ]:  # pragma: no cover - compiled
    """The problem of a warm correction solve.

    :param scaled: u / U_c = exp(log_u - top) (0 where log_u = -inf).
    :returns: (dom: unknown cells with top - depth < log_u < top + span or changed, r: the
        scaled field's residual sum_n u_n - 4 u at the dom cells next to a change (0
        elsewhere), bounding box of dom as r0, r1, c0, c1 (half-open; empty: r0 = r1)).
    """
    h, w = log_u.shape
    gr, gc = goal
    dom = np.zeros((h, w), np.bool_)
    r = np.zeros((h, w))
    r0, r1, c0, c1 = h, 0, w, 0
    for i in range(1, h - 1):
        for j in range(1, w - 1):
            if not reach[i, j] or (i == gr and j == gc):
                continue
            lu = log_u[i, j]
            if changed[i, j] or (top - depth < lu < top + span):
                dom[i, j] = True
                r0 = min(r0, i)
                r1 = max(r1, i + 1)
                c0 = min(c0, j)
                c1 = max(c1, j + 1)
    for i in range(1, h - 1):
        for j in range(1, w - 1):
            if not dom[i, j]:
                continue
            c_up, c_down, c_left, c_right = cross(changed, i, j)
            if changed[i, j] or c_up or c_down or c_left or c_right:
                up, down, left, right = cross(scaled, i, j)
                r[i, j] = up + down + left + right - 4.0 * scaled[i, j]
    if r1 == 0:
        r0 = 0
    return dom, r, r0, r1, c0, c1


@jit
def apply_correction(log_u: NDArray[np.float64], d: NDArray[np.float64], *,
                     sub: NDArray[np.bool_], corner: tuple[int, int],
                     scaled: NDArray[np.float64], top: float) -> None:  # pragma: no cover
    """log_u = log(scaled + d) + top on the ``sub`` cells of a box, in place.

    The box's first cell is ``corner``; -inf where scaled + d is not positive; d is the
    box's correction (flat).
    """
    bh, bw = sub.shape
    r0, c0 = corner
    for i in range(bh):
        for j in range(bw):
            if sub[i, j]:
                v = scaled[r0 + i, c0 + j] + d[i * bw + j]
                log_u[r0 + i, c0 + j] = np.log(v) + top if v > 0.0 else -np.inf


@jit
def refresh_cells(log_u: NDArray[np.float64], u: NDArray[np.float64], *,
                  old_log_u: NDArray[np.float64], reach: NDArray[np.bool_],
                  goal: tuple[int, int], cells: NDArray[np.bool_], eps: float,
                  vx: NDArray[np.float64],
                  vy: NDArray[np.float64]) -> float:  # pragma: no cover - compiled
    """The max relative Laplace residual over ``cells`` after a warm correction.

    Also recomputes vx, vy in place at the ``cells`` where log u or a neighbour's moved by
    more than ``eps`` since ``old_log_u`` (or became finite or infinite).

    :param u: exp(log_u).
    """
    h, w = log_u.shape
    gr, gc = goal
    shifted = np.zeros((h, w), np.bool_)
    for i in range(h):
        for j in range(w):
            a, b = log_u[i, j], old_log_u[i, j]
            shifted[i, j] = not (abs(a - b) <= eps or (a == -np.inf and b == -np.inf))
    res = 0.0
    for i in range(1, h - 1):
        for j in range(1, w - 1):
            if not cells[i, j]:
                continue
            at_goal = i == gr and j == gc
            if reach[i, j] and not at_goal:
                d = cell_residual(log_u, u, i, j)
                if d > res:
                    res = d
            s_up, s_down, s_left, s_right = cross(shifted, i, j)
            if not (shifted[i, j] or s_up or s_down or s_left or s_right):
                continue
            if reach[i, j] and not at_goal and np.isfinite(log_u[i, j]):
                set_unit_gradient(log_u, u, i, j, vx, vy)
            else:
                vx[i, j] = 0.0
                vy[i, j] = 0.0
    return res
