"""The paper's comparisons, regenerated: ``ispace experiment NAME`` (see :mod:`.base`).

Each experiment is a module of this package with an ``EXPERIMENT``; :data:`NAMES` lists
them in the report's order (the paper's order of sections). Beside them: the framework
(``base``, ``common``), the report (``report``), the command (``cli``), many runs at once
in worker processes (``run_pool``) and the GSM gain table's tuner (``gsm_tune``, ``ispace
gsm-tune``). Both commands reach ``ispace`` through the entry point group
``ispace.commands``.
"""

from __future__ import annotations

from importlib import import_module

from ispace_experiments.base import Experiment

# module name -> experiment name, in the paper's order
_MODULES = {
    'lookahead': 'lookahead',
    'case1': 'case1',
    'case2': 'case2',
    'curvature': 'curvature',
    'fm_vs_hpf': 'fm-vs-hpf',
    'recovery': 'recovery',
    'reversal': 'reversal',
    'unreachable': 'unreachable',
    'lighting': 'lighting',
    'multi': 'multi',
    'cost': 'cost',
    'cost_scaling': 'cost-scaling',
    'sor': 'sor',
    'sec7': 'sec7',
}
NAMES = tuple(_MODULES.values())


def experiment(name: str) -> Experiment:
    """The experiment of a name.

    :raises ValueError: an unknown name (the message lists the known ones).
    """
    for module, exp_name in _MODULES.items():
        if exp_name == name:
            found: Experiment = import_module(f'{__name__}.{module}').EXPERIMENT
            return found
    raise ValueError(f'no experiment {name!r}: one of {", ".join(NAMES)}')
