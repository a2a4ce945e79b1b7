"""``harmonic.warm_up`` leaves no kernel for the first solves to compile (a subprocess)."""

from __future__ import annotations

import subprocess
import sys

WARM_UP_CHECK = """
import importlib, pathlib, re
import numba
from ispace_planner import harmonic
from ispace_planner.gridmaps import maze, random_obstacles

harmonic.warm_up()
source = ''.join(p.read_text() for p in pathlib.Path(harmonic.__file__).parent.glob('*.py'))
kinds = 'multigrid|cg|grid_ops|log_field|correction|rounds|relaxation'
calls = set(re.findall(r'\\b(' + kinds + r')\\.(\\w+)\\(', source))
dispatchers = {}
for module, name in calls:
    kernel = getattr(importlib.import_module('ispace_planner.kernels.' + module), name)
    if isinstance(kernel, numba.core.registry.CPUDispatcher):
        dispatchers[module + '.' + name] = kernel
before = {n: len(d.signatures) for n, d in dispatchers.items()}
missing = sorted(n for n, k in before.items() if k == 0)
occ = random_obstacles(60, 80, count=10, seed=2)
occ[30, 40] = False
hf = harmonic.solve(occ, (30, 40))
for cell in [(5, 5), (30, 38), (50, 70)]:
    changed = occ.copy()
    changed[cell] = not changed[cell]
    harmonic.solve(changed, (30, 40), warm=hf)
harmonic.solve(maze(8, 3, seed=4), (1, 1))
after = {n: len(d.signatures) for n, d in dispatchers.items()}
grown = sorted(n for n in before if after[n] != before[n])
print(len(dispatchers), 'kernels, missing', missing, 'grown', grown)
"""


def test_warm_up_compiles_every_kernel_the_solver_calls():
    """After ``warm_up`` no solve meets a kernel (or an argument type) not compiled yet.

    Otherwise the planner's first small change on a fresh install would stop for seconds of
    compilation.
    """
    out = subprocess.run([sys.executable, '-c', WARM_UP_CHECK], capture_output=True,
                         text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    count, rest = out.stdout.strip().splitlines()[-1].split(' ', 1)
    assert int(count) >= 17, out.stdout  # the kernels that the solver modules call
    assert rest == 'kernels, missing [] grown []', out.stdout
