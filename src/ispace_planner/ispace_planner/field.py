"""What the harmonic field solver takes and returns: ``SolverConfig`` and ``HarmonicField``."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

METHODS = ('mg', 'sor')
KINDS = ('unchanged', 'corrected', 'full', 'sor')  # HarmonicField.kind


@dataclass(frozen=True)
class SolverConfig:
    """How ``solve`` computes the field.

    :param method: 'mg' (multigrid CG on u with rescaled re-solves) or 'sor' (the paper's).
    :param max_iterations: most CG iterations per solve.
    :param smoothing_sweeps: red-black Gauss-Seidel sweeps before and after each coarse
        correction; ``coarse_sweeps`` on the coarsest level.
    :param tolerance: CG stopping rule, relative residual 2-norm of the linear system.
    :param laplace_tolerance: relative discrete-Laplacian residual |sum u_n - 4 u| / (4 u)
        guaranteed on every resolved free cell; cells whose u is too small for it are
        re-solved with rescaled boundary values.
    :param max_rescales: most rescaled re-solves of the deep region.
    :param sor_iterations: sweeps of the 'sor' method (fixed count, as in the paper).
    :param sor_omega: over-relaxation factor of the 'sor' method, in (0, 2).
    :param warm_fraction: largest fraction of changed cells for which a previous field
        is used: returned as is for an unchanged map, corrected (below), or its deep regions
        reused where nothing changed in or around them.
    :param local_max_updates: a warm re-solve toward the same goal corrects the old field
        (see ``correction_iterations``) and then relaxes log u where the Laplace residual is
        still above ``laplace_tolerance`` (work-list Gauss-Seidel); past this many cell
        updates the full solve takes over.
    :param correction_iterations: most CG iterations of that correction solve.
    :raises ValueError: an unknown method or ``sor_omega`` outside (0, 2).
    """

    method: str = 'mg'
    tolerance: float = 1e-13
    laplace_tolerance: float = 1e-6
    max_rescales: int = 12
    sor_iterations: int = 500
    sor_omega: float = 1.9
    warm_fraction: float = 0.02
    max_iterations: int = 500
    local_max_updates: int = 50000
    correction_iterations: int = 20
    smoothing_sweeps: int = 2
    coarse_sweeps: int = 8

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise ValueError(f'method {self.method!r} is not one of {", ".join(METHODS)}')
        if not 0.0 < self.sor_omega < 2.0:
            raise ValueError(f'sor_omega {self.sor_omega} is not in (0, 2)')


@dataclass
class HarmonicField:
    """The solved field on the grid it was solved on (array axes: row, col).

    :param log_u: log(1 - phi); -inf where u = 0 (obstacles, border, unreachable cells).
    :param key: the potential the path climbs, increasing toward the goal: log_u on
        resolved cells, below every resolved value on fallback cells, -inf elsewhere.
    :param vx: unit -grad(phi) along +column; 0 where undefined. ``vy`` along +row.
    :param reachable: free cells 4-connected to the goal (goal included).
    :param stalls: reachable non-goal cells without a strictly higher 4-neighbour.
    :param fallback_cells: reachable cells ordered by distance, not by the harmonic solve.
    :param residual: max relative Laplace residual over resolved free cells.
    :param iterations: CG iterations in all (of the correction, for a corrected field).
    :param warm_started: returned unchanged, corrected, or deep regions reused from ``warm``.
    :param local_updates: log-u relaxation updates after a correction.
    :param kind: how it was computed: 'unchanged' (the previous field, same map),
        'corrected' (a correction of the previous field), 'full' (a full solve, deep regions
        perhaps reused) or 'sor'.
    """

    log_u: NDArray[np.float64]
    key: NDArray[np.float64]
    vx: NDArray[np.float64]
    vy: NDArray[np.float64]
    reachable: NDArray[np.bool_]
    goal: tuple[int, int]
    method: str
    iterations: int = 0
    rescales: int = 0
    stalls: int = 0
    fallback_cells: int = 0
    residual: float = 0.0
    warm_started: bool = False
    local_updates: int = 0
    reused_regions: int = 0
    seconds: float = 0.0
    kind: str = 'full'
    _cache: dict[str, Any] = field(default_factory=dict, repr=False)

    @property
    def phi(self) -> NDArray[np.float64]:
        """Phi = 1 - u (rounds to 1 in float wherever u < 1e-16)."""
        return 1.0 - np.exp(self.log_u)

    @property
    def reachable_goal(self) -> bool:
        """Whether any cell besides the goal reaches it (False when it is boxed in)."""
        return int(self.reachable.sum()) > 1
