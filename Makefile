# Two commands for newcomers: `make eval` (the main job) and `make test` (the suite).
# Each creates .venv and installs the package on first use.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: eval test test-fast lint setup clean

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

# The edit-test loop's tier: ruff and the unit and contract tests, everything but the tests
# marked slow (tests/conftest.py, SLOW_FILES and SLOW_TESTS: the studies and their store runs,
# long closed-loop episodes and look-aheads, two-device runs, Ray clusters), in the same
# worker processes; its goal is 3 min on the quiet 2-core machine. `make test` runs every test.
test-fast: $(STAMP) lint
	$(BIN)/python -m pytest -q -n $(TEST_WORKERS) --dist loadfile --no-loadscope-reorder -m "not slow" $(ARGS)

clean:
	rm -rf $(VENV) .pytest_cache
