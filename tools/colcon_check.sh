#!/usr/bin/env bash
# CI's colcon step: the tree builds with colcon, its tests run with colcon test, and a run in
# processes works from the install (there is no `ros2 run` here: `source install/setup.bash`
# must put `ispace` on PATH, and the runs must find each node's script in the install
# through the ament index). colcon-core needs setuptools < 80, so this has a venv of its own
# (.venv-colcon: requirements.txt, then tools/requirements-colcon.txt).
set -euo pipefail
cd "$(dirname "$0")/.."
root=$PWD
python=${PYTHON:-python3}
venv=$root/.venv-colcon
if [ ! -x "$venv/bin/colcon" ]; then
  "$python" -m venv "$venv"
  "$venv/bin/python" -m pip install --quiet --disable-pip-version-check -r requirements.txt
  "$venv/bin/python" -m pip install --quiet --disable-pip-version-check \
    -r tools/requirements-colcon.txt
fi
work=$(mktemp -d /tmp/ispace-colcon.XXXXXX)
trap 'rm -rf "$work"' EXIT
# a copy of the tracked sources: colcon writes beside them (egg-info), the checkout stays clean
git ls-files -z src | tar --null -T - -cf - | tar -C "$work" -xf -
cd "$work"
echo "colcon build ($work)"
"$venv/bin/colcon" --log-base log build --base-paths src --event-handlers console_cohesion- \
  > build.log 2>&1 || { tail -50 build.log; exit 1; }
grep -E '^Summary' build.log
(
  set +u
  # shellcheck disable=SC1091
  source "$venv/bin/activate"
  # shellcheck disable=SC1091
  source install/setup.bash
  set -u
  found=$(command -v ispace)
  case $found in
    "$work"/install/*) echo "ispace on PATH from the install: $found" ;;
    *) echo "error: ispace on PATH is $found, not the install's"; exit 1 ;;
  esac
  # every node script of the graph resolves to the install, not to the venv
  python - <<'PY'
import os
from ispace_bringup.graph import GRAPH
from ispace_common.scripts import script_path
for e in GRAPH:
    path = script_path(e.module.split('.')[0], e.script)
    assert str(path).startswith(os.getcwd() + '/install/'), (e.script, path)
print(f'{len(GRAPH)} node scripts from the install')
PY
  echo 'ispace run --processes from the install'
  ispace run --processes --world default --delay 0.3 --time-limit 180 --out run > run.log 2>&1 \
    || { tail -40 run.log; exit 1; }
  python - <<'PY'
import json
summary = json.load(open('run/summary.json'))
assert summary['reached'] and summary['mode'] == 'processes', summary.get('reason')
print(f"arrived: {summary['total_time_s']} s, max error {summary['max_error_cm']} cm")
PY
  echo 'colcon test (ispace_common, ispace_delay)'
  "$venv/bin/colcon" --log-base log test --base-paths src \
    --packages-select ispace_common ispace_delay --event-handlers console_cohesion- \
    > test.log 2>&1 || { tail -50 test.log; exit 1; }
  "$venv/bin/colcon" test-result --test-result-base build --verbose \
    | tail -5
)
