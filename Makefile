# Grasp Explorer: `make run` starts the server on the default model, `make test` passes the tests.
# Both create a local virtual environment (.venv) and install what they need into it.

PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: run test test-fast bench clean lock upgrade

# Installs are reproducible: every package (pip and setuptools too) at the exact version in $(LOCK).
# The editable install builds with the venv's locked setuptools (no build isolation, which would
# fetch the newest). pyproject.toml keeps its ranges for library users; `make upgrade` moves the lock.
LOCK := constraints.txt

$(STAMP): pyproject.toml $(LOCK)
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet -c $(LOCK) pip setuptools
	$(BIN)/python -m pip install --quiet --no-build-isolation -c $(LOCK) -e ".[test]"
	touch $(STAMP)

run: $(STAMP)
	$(BIN)/grasp-explorer serve

# Browser tests drive Debian's Chromium (Playwright cannot download its own browser here).
CHROMIUM ?= /usr/bin/chromium

$(CHROMIUM):
	apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium

# The browser tests' waits (timeouts only, never an asserted duration) are this many times Playwright's
# defaults: 2 keeps a busy CI machine green at no cost to a quiet one (README, "Tests and benchmark").
GRASP_EXPLORER_TEST_WAIT_FACTOR ?= 2
export GRASP_EXPLORER_TEST_WAIT_FACTOR

test: $(STAMP) $(CHROMIUM)
	GRASP_EXPLORER_LOCK=$(LOCK) $(BIN)/python -m pytest -q --durations=30

# The quick check while editing: every test but the browser's and the slow ones (markers in pyproject.toml).
test-fast: $(STAMP)
	GRASP_EXPLORER_LOCK=$(LOCK) $(BIN)/python -m pytest -q -m "not browser and not slow"

# `make lock` resolves the newest versions that pyproject.toml allows into $(LOCK), in a scratch venv;
# `make upgrade` does that and then installs the new lock and runs the whole suite. Run it as a
# deliberate step (a new numpy, scipy or viser), on its own commit, and commit the lock only when
# the tests pass.
LOCK_VENV := $(VENV)-lock

lock:
	rm -rf $(LOCK_VENV)
	$(PYTHON) -m venv $(LOCK_VENV)
	$(LOCK_VENV)/bin/python -m pip install --quiet --upgrade pip setuptools
	$(LOCK_VENV)/bin/python -m pip install --quiet --no-build-isolation -e ".[test]"
	{ echo "# The exact versions \`make test\` and the Dockerfile install (pip -c). Made by \`make lock\` on $$(date -u +%F)"; \
	  echo "# with $$($(LOCK_VENV)/bin/python -V) on $$(uname -sm); refresh with \`make upgrade\` (README, \"Reproducible installs\")."; \
	  $(LOCK_VENV)/bin/python -m pip freeze --all --exclude-editable; } > $(LOCK).new
	mv $(LOCK).new $(LOCK)
	rm -rf $(LOCK_VENV)

upgrade: lock
	$(MAKE) test

bench: $(STAMP)
	$(BIN)/python bench/bench_decompose.py
	$(BIN)/python bench/bench_api.py
	$(BIN)/python bench/bench_explorer.py
	$(BIN)/python bench/bench_optimize.py
	$(BIN)/python bench/bench_dynamics.py
	$(BIN)/python bench/bench_sweep.py
	$(BIN)/python bench/bench_classroom.py
	$(BIN)/python bench/bench_robots.py

clean:
	rm -rf $(VENV) $(LOCK_VENV) .pytest_cache
