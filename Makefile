# The two commands: `make demo` and `make test`. Both build .venv on first use.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
PACKAGES := $(sort $(wildcard src/ispace_*))
SETUPS := $(foreach p,$(PACKAGES),$(p)/setup.py)
STAMP := $(VENV)/.installed

.PHONY: all install test test-under-load lint typecheck chromium kernels demo bench soak \
  experiments clean

all: test

$(BIN)/python:
	@$(PYTHON) -c 'import sys; assert sys.version_info >= (3, 10), "Python 3.10+ is needed"'
	@$(PYTHON) -m venv $(VENV) || { rm -rf $(VENV); \
	  echo 'Python lacks venv/ensurepip: on Debian/Ubuntu run apt-get install python3-venv'; \
	  exit 1; }

$(STAMP): $(BIN)/python requirements.txt $(SETUPS)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check -r requirements.txt
	$(BIN)/python -m pip install --quiet --disable-pip-version-check --no-deps \
	  --no-build-isolation $(foreach p,$(PACKAGES),-e $(p))
	@touch $@

install: $(STAMP)

lint: $(STAMP)
	$(BIN)/ruff check .

# mypy --strict on every module that imports no rclpy (tools/typecheck.py finds them).
typecheck: $(STAMP)
	$(BIN)/python tools/typecheck.py

# Debian's Chromium for the console's browser tests, installed when root with apt-get;
# never fails (without it those tests skip and say why).
chromium:
	@sh tools/ensure_chromium.sh

# Two pytest workers (pytest-xdist): the tests marked `host` (processes, DDS domains, ports,
# namespaces, paced runs) one at a time on one of them, the rest spread over both. (Three were
# faster, but with two busy loops beside them a paced run starved and failed.)
PYTEST_WORKERS ?= 2
test: lint typecheck chromium kernels
	$(BIN)/python -m pytest -n $(PYTEST_WORKERS) --dist loadgroup

# Compile (or load from numba's cache in __pycache__) the planner's and perception's kernels
# once, before the test workers and the processes they start would each compile them.
kernels: $(STAMP)
	$(BIN)/python -c 'from ispace_planner import harmonic; from ispace_perception import \
	  kernels; harmonic.warm_up(); kernels.warm_up()'

# The whole loop on the default world with 0.3 s of delay, headless.
demo: $(STAMP)
	$(BIN)/ispace run --world default --delay 0.3 --out results/demo --overwrite

# make test 5 times, each with two busy loops beside it (report in results/under_load/).
test-under-load: $(STAMP)
	$(BIN)/python tools/under_load.py --runs 5 --busy 2 -- $(MAKE) test

bench: $(STAMP)
	$(BIN)/python bench/run.py

# The paper's comparisons, every experiment at 3 seeds (results/experiments/REPORT.md).
experiments: $(STAMP)
	$(BIN)/ispace experiment all --out results/experiments

# 10 minutes of the whole loop in processes at 640 x 480, 30 Hz (not part of `make bench`).
soak: $(STAMP)
	$(BIN)/python bench/soak.py

clean:
	rm -rf $(VENV) results build install log
