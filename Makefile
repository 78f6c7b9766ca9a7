# Grasp Explorer: `make run` starts the server on the default model, `make test` passes the tests.
# Both create a local virtual environment (.venv) and install what they need into it.

PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: run test bench clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e ".[test]"
	touch $(STAMP)

run: $(STAMP)
	$(BIN)/grasp-explorer serve

# Browser tests drive Debian's Chromium (Playwright cannot download its own browser here).
CHROMIUM ?= /usr/bin/chromium

$(CHROMIUM):
	apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium

test: $(STAMP) $(CHROMIUM)
	$(BIN)/python -m pytest -q

bench: $(STAMP)
	$(BIN)/python bench/bench_decompose.py
	$(BIN)/python bench/bench_api.py
	$(BIN)/python bench/bench_explorer.py
	$(BIN)/python bench/bench_optimize.py
	$(BIN)/python bench/bench_dynamics.py
	$(BIN)/python bench/bench_sweep.py
	$(BIN)/python bench/bench_classroom.py

clean:
	rm -rf $(VENV) .pytest_cache
