# Two commands for newcomers: `make eval` (the main job) and `make test` (the suite).
# Each creates .venv and installs the package on first use.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: eval test lint setup clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install --upgrade pip
	$(BIN)/python -m pip install -e ".[test]"
	touch $(STAMP)

setup: $(STAMP)

eval: $(STAMP)
	$(BIN)/python -m experiments.sim_eval $(ARGS)

lint: $(STAMP)
	$(BIN)/ruff check .

# The suite runs in TEST_WORKERS pytest-xdist processes, one test file each at a time
# (module fixtures stay in one process), handed out slowest first (tests/conftest.py,
# SLOW_FIRST); TEST_WORKERS=0 runs it in this process.
TEST_WORKERS ?= 2

test: $(STAMP) lint
	$(BIN)/python -m pytest -q -n $(TEST_WORKERS) --dist loadfile --no-loadscope-reorder $(ARGS)

clean:
	rm -rf $(VENV) .pytest_cache
