"""The paper's relaxation as a compiled kernel: red-black SOR sweeps on phi (no ROS).

A sweep updates every red cell ((row + col) even) from its four neighbours, then every
black cell, each by ``phi += omega * (mean of the 4 neighbours - phi)``. The red cells'
neighbours are all black, so updating in place gives the same values as a whole-colour
update from a copy (the numpy reference in the tests).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ispace_planner.kernels import jit


@jit
def sor_sweeps(phi: NDArray[np.float64], unknown: NDArray[np.bool_], *, omega: float,
               sweeps: int) -> NDArray[np.float64]:  # pragma: no cover - compiled
    """``sweeps`` red-black SOR sweeps on ``phi`` in place (only ``unknown`` cells move).

    :param unknown: cells relaxed; never on the array border (the stencil stays inside).
    :returns: ``phi``.
    """
    h, w = phi.shape
    for _ in range(sweeps):
        for colour in range(2):
            for i in range(1, h - 1):
                start = 1 + (i + 1 + colour) % 2
                for j in range(start, w - 1, 2):
                    if unknown[i, j]:
                        avg = 0.25 * (phi[i - 1, j] + phi[i + 1, j] + phi[i, j - 1]
                                      + phi[i, j + 1])
                        phi[i, j] += omega * (avg - phi[i, j])
    return phi
