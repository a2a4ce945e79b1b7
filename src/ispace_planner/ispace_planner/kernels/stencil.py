"""The 5-point stencil: the four neighbours of a cell, read in one place (inlined).

The helpers return the neighbours in a fixed order, (row - 1, row + 1, col - 1, col + 1),
named up, down, left, right in array axes; each caller combines them in the order its
arithmetic has always used, so that every sum rounds the same way.
"""

from __future__ import annotations

from typing import Any

from numpy.typing import NDArray

from ispace_planner.kernels import jit_inline

# (d_row, d_col) of the 4-neighbours, in the order every search visits them
OFFSETS = ((0, 1), (0, -1), (1, 0), (-1, 0))


@jit_inline
def cross(a: NDArray[Any], i: int, j: int) -> tuple[Any, Any, Any, Any]:
    """The 4-neighbours (up, down, left, right) of cell (i, j) of the 2-D array ``a``."""
    return a[i - 1, j], a[i + 1, j], a[i, j - 1], a[i, j + 1]


@jit_inline
def cross_flat(a: NDArray[Any], k: int, w: int) -> tuple[Any, Any, Any, Any]:
    """The 4-neighbours (up, down, left, right) of flat index ``k`` of a ``w`` wide grid."""
    return a[k - w], a[k + w], a[k - 1], a[k + 1]
