# Two entry points on a fresh machine with only python3: `make demo` and `make test`.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
PIP := $(VENV)/bin/pip
LOGTOOL := $(VENV)/bin/logtool

.PHONY: demo test install install-test clean bench

$(VENV)/.stamp-install: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PIP) install --quiet --upgrade pip
	$(PIP) install --quiet -e .
	touch $@

$(VENV)/.stamp-test: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PIP) install --quiet --upgrade pip
	$(PIP) install --quiet -e '.[test]'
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
	$(LOGTOOL) evaluate $(DEMO_WORK)/models/*.json sample_logs/*.bin --jobs 2 --horizons model --out $(DEMO_WORK)/eval
	$(LOGTOOL) report $(DEMO_WORK)/eval/results.json $(DEMO_WORK)/models/*.json --out reports/demo
	@echo "demo report: reports/demo/index.html"

# The house rules first (lint, then the import layers of pyproject.toml), then the tests.
test: $(VENV)/.stamp-test
	$(VENV)/bin/ruff check logtool tests benchmarks scripts
	$(VENV)/bin/lint-imports
	$(PY) -m pytest -q

bench: $(VENV)/.stamp-install
	$(PY) benchmarks/ingest.py
	$(PY) benchmarks/identify.py
	$(PY) benchmarks/replay.py
	$(PY) benchmarks/cli_startup.py

clean:
	rm -rf $(VENV) build *.egg-info
