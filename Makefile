# Two entry points on a fresh machine with only python3: `make demo` and `make test`.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
PIP := $(VENV)/bin/pip
LOGTOOL := $(VENV)/bin/logtool

.PHONY: demo test test-long install install-test clean bench fleet-demo bench-fleet

# The demo and the benchmarks run with the `fast` extra (numba: the compiled RLS update; without
# it the pure-Python update runs, with the same numbers; the ADMC step is then about 2x slower).
# --no-compile: pip would byte-compile every module of every package it installs (pandas' own tests,
# scipy's, bokeh's: measured 2026-12-22, 78 s of the 88 s the test install took, against 29 s without);
# the interpreter compiles the modules logtool imports on their first import and keeps them.
$(VENV)/.stamp-install: pyproject.toml Makefile
	$(PYTHON) -m venv $(VENV)
	$(PIP) install --quiet --no-compile --upgrade pip
	$(PIP) install --quiet --no-compile -e '.[fast]'
	touch $@

$(VENV)/.stamp-test: pyproject.toml Makefile
	$(PYTHON) -m venv $(VENV)
	$(PIP) install --quiet --no-compile --upgrade pip
	$(PIP) install --quiet --no-compile -e '.[test]'
	# the modules the suite imports compiled once, in one process (pytest's collection imports them), rather
	# than by each of the three workers at once (measured: 14 s here against some 25 s more in the run);
	# a collection error is the test run's to report
	$(PY) -m pytest -q --collect-only -p no:cacheprovider > /dev/null 2>&1 || true
	touch $@ $(VENV)/.stamp-install

install: $(VENV)/.stamp-install
install-test: $(VENV)/.stamp-test

DEMO_WORK := build/demo

# The whole review on the bundled flights: identify each, replay and score, report.
# The replay takes the DMC horizons from each model's own tuning rule (eq. 3.106):
# the seed's p = 5 was tuned for its much faster plant (docs/replay.md).
demo: $(VENV)/.stamp-install
	rm -rf $(DEMO_WORK)
	$(LOGTOOL) identify sample_logs/*.bin --each --out $(DEMO_WORK)/models --jobs 2
	# no timings (Table 4.4, the step times) in the committed report: the same inputs give the
	# same files, so the demo leaves git status clean; `make bench` measures them
	$(LOGTOOL) evaluate $(DEMO_WORK)/models/*.json sample_logs/*.bin --jobs 2 --horizons model --no-timing --out $(DEMO_WORK)/eval
	# the seed's claims beside logtool's values
	$(LOGTOOL) reproduce --no-timing --out $(DEMO_WORK)/reproduce
	# --overwrite: reports/demo also holds the fleet dashboard (fleet/) and the screenshots, written below
	$(LOGTOOL) report $(DEMO_WORK)/eval/results.json $(DEMO_WORK)/models/*.json $(DEMO_WORK)/reproduce/reproduce.json --out reports/demo --jobs 2 --fleet fleet --overwrite
	# the fleet dashboard of the bundled flights (the index links to it); they have no GPS time and are
	# dated by their files' times, which a clone sets: copies with fixed times give the same bytes
	$(PY) scripts/demo_fleet_logs.py sample_logs $(DEMO_WORK)
	$(LOGTOOL) fleet ingest $(DEMO_WORK)/sample_logs --out $(DEMO_WORK)/fleet --workers 2
	# --parent-static: its pages load the report folder's BokehJS (the library once in reports/demo)
	$(LOGTOOL) fleet report $(DEMO_WORK)/fleet --out reports/demo/fleet --parent-static
	# screenshots of the index, a flight, an identification page and the fleet dashboard at 1400 px
	# (README's overview image is the index's); one line and no screenshot without chromium
	$(PY) scripts/screenshots.py reports/demo --fleet reports/demo/fleet
	@echo "demo report: reports/demo/index.html"

FLEET_WORK := build/fleet

# A simulated fleet (8 vehicles x 20 days x 3 flights; two of them degrade), ingested on a
# 2-worker local Dask cluster into a Parquet dataset (its progress bar on stderr), compacted,
# queried, and reported with drift flags.
fleet-demo: $(VENV)/.stamp-install
	rm -rf $(FLEET_WORK)
	$(LOGTOOL) simulate --fleet --vehicles 8 --days 20 --flights-per-day 3 --out $(FLEET_WORK)/logs --jobs 2
	$(LOGTOOL) fleet ingest $(FLEET_WORK)/logs --out $(FLEET_WORK)/dataset --workers 2
	$(LOGTOOL) fleet compact $(FLEET_WORK)/dataset
	$(LOGTOOL) fleet query $(FLEET_WORK)/dataset "SELECT vehicle, count(*) AS flights, round(median(hover_throttle_frac), 4) AS hover_throttle_frac, round(median(battery_res_ohm), 4) AS res_ohm FROM flights GROUP BY vehicle ORDER BY vehicle"
	$(LOGTOOL) fleet report $(FLEET_WORK)/dataset --out $(FLEET_WORK)/report
	@echo "fleet report: $(FLEET_WORK)/report/index.html"

# Bytecode is written even where the environment says not to (PYTHONDONTWRITEBYTECODE): the suite
# starts hundreds of interpreters (CLI subprocesses, fork and Dask workers, pytest's two), each of
# which would otherwise compile logtool and the test modules from source again (measured: pytest's
# collection 10.6 s a worker without the .pyc files, about 2 s with them).
unexport PYTHONDONTWRITEBYTECODE

# pytest's exit 5 (no test collected, e.g. no test marked `long` any more) is not a failure of a target.
PYTEST = $(PY) -m pytest -q $(1) || [ $$? -eq 5 ]

# The house rules first (lint, then the import layers of pyproject.toml), then the tests but the long
# runs (marker `long`: the 2,000-case fuzz, each sysid module imported in fresh interpreters), whose
# fast forms it runs; `make test-long` runs those, and .ci/run runs both. Three pytest-xdist
# workers on the two cores, each test file on one worker (`--dist loadfile`: a file's module
# fixtures are built once, as in one process): the workers spend part of their time waiting on
# the processes they start (the CLI, Dask workers, Chromium), and a third keeps both cores busy
# (measured 2026-12-22 in a clone that had run: 2 min 50 s against 3 min 0 s with four, 3 min 27 s
# against 4 min 28 s with two; `make test` from a fresh clone 3 min 59 s to 4 min 56 s, README's Tests section).
test: $(VENV)/.stamp-test
	$(VENV)/bin/ruff check logtool tests benchmarks scripts
	$(VENV)/bin/lint-imports
	$(call PYTEST,-n 3 --dist loadfile -m "not long")

test-long: $(VENV)/.stamp-test
	$(call PYTEST,-n 2 --dist loadfile -m long)

bench: $(VENV)/.stamp-install
	$(PY) benchmarks/ingest.py
	$(PY) benchmarks/identify.py
	$(PY) benchmarks/replay.py
	$(PY) benchmarks/replay.py --pure
	$(PY) benchmarks/cli_startup.py

# 500 simulated logs ingested serially and on a 2-worker LocalCluster (several minutes).
bench-fleet: $(VENV)/.stamp-install
	nice $(PY) benchmarks/fleet.py

clean:
	rm -rf $(VENV) build *.egg-info
