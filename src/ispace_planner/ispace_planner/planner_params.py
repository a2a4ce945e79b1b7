"""The planner node's parameters and the solver configuration they give (no node here)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from ispace_common.params import AUTOSTART, Param

from ispace_planner.harmonic import METHODS, SolverConfig
from ispace_planner.traffic_input import TRAFFIC_PARAMS

# The baseline planner (paper Sec. V.C): a fast marching path on ``plan``, no field.
FM = 'fm'
FM_REPLANS = ('map', 'goal')

PARAMS = (
    Param('method', 'mg', "Field solver: multigrid CG on 1 - phi, or the paper's SOR; fm: "
          'the baseline, a fast marching path (nav_msgs/Path on plan) and no field.',
          choices=(*METHODS, FM)),
    Param('fm_replan', 'map', 'fm: when the path is planned: map = again on every changed '
          "edge map, from the robot's newest pose; goal = once per goal, before the UGV moves "
          "(the paper's Sec. V.D(3): the robot then tracks that path whatever the map shows).",
          choices=FM_REPLANS),
    Param('tolerance', 1e-13, 'CG stopping rule: relative residual of the linear system.',
          low=1e-16, high=1e-4),
    Param('laplace_tolerance', 1e-6,
          'Relative discrete-Laplacian residual guaranteed on resolved free cells.',
          low=1e-12, high=1e-2),
    Param('max_rescales', 12, 'Most rescaled re-solves of the region where 1 - phi is tiny.',
          low=0, high=256),
    Param('sor_iterations', 500, 'Sweeps of the sor method (fixed count, as in the paper).',
          low=1, high=100000),
    Param('sor_omega', 1.9, 'Over-relaxation factor of the sor method.', low=0.05, high=1.99),
    Param('warm_fraction', 0.02,
          'Largest fraction of changed cells for which the last field is reused or corrected.',
          low=0.0, high=1.0),
    Param('occupied_threshold', 50, 'Edge map cells at or above this value are obstacles.',
          low=1, high=100),
    Param('body_radius', 0.12, 'UGV body radius [m]: edges are grown by it plus '
          'clearance_margin, and a disc of it around the UGV stays free.', low=0.0, high=2.0),
    Param('clearance_margin', 0.01, 'Grown beyond the body radius: the least clearance a '
          'followed path keeps from an edge [m].', low=0.0, high=1.0),
    *TRAFFIC_PARAMS,
    AUTOSTART,
)


def solver_config(values: Mapping[str, Any]) -> SolverConfig:
    """The solver's configuration from the node's parameter values."""
    return SolverConfig(
        method='mg' if values['method'] == FM else values['method'],
        tolerance=values['tolerance'],
        laplace_tolerance=values['laplace_tolerance'], max_rescales=values['max_rescales'],
        sor_iterations=values['sor_iterations'], sor_omega=values['sor_omega'],
        warm_fraction=values['warm_fraction'],
    )
