"""Compiled (numba) kernels of the harmonic field solver, one module per concern (no ROS).

- ``stencil``: the 5-point stencil's neighbour reads, written once and inlined everywhere.
- ``multigrid``: the levels of a mask in red-black layout, smoothing, transfers, V-cycle.
- ``cg``: conjugate gradients on u preconditioned by the V-cycle, the right-hand side and
  the per-cell residual check.
- ``grid_ops``: breadth-first searches (flood fill, steps from a set, fallback ordering,
  climbing chains), the stall mask, erosion and dilation by the 4-neighbour cross.
- ``log_field``: the field kept as log u: Laplace residuals, directions, work-list relaxation.
- ``correction``: the problem and the update of a warm correction of a previous field.

Grids are C-ordered arrays in array axes (row, col); a cell is *unknown* when its value is
solved for (the 5-point Laplace equation holds there), every other cell is a Dirichlet cell.
Unknown cells never lie on the array border, so stencils never leave the array. Every kernel
is compiled once and cached in ``__pycache__`` (``cache=True``); ``nogil`` lets other threads
of the process run while a solve does. The kernels called from Python take keyword-only
options; the ones that other kernels call take positional parameters, because numba cannot
bind keyword-only parameters in a compiled call.
"""

from __future__ import annotations

import numba

jit = numba.njit(cache=True, nogil=True)
# helpers called per cell or per row are inlined in numba's IR: a compiled call that takes
# arrays increments and decrements their reference counts, which costs more than a stencil
jit_inline = numba.njit(cache=True, nogil=True, inline='always')
