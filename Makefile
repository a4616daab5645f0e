VENV ?= .venv
PYTHON ?= python3
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
RUN_ARGS ?= run --preset pendulum-uniform --no-ui
# pytest-xdist processes for `make test` (3 on 2 cores: a test often waits on its subprocesses).
TEST_WORKERS ?= 3

.PHONY: install constraints run test test-fast bench soak soak-short clean

$(STAMP): pyproject.toml constraints.txt
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check -c constraints.txt -e '.[dev]'
	touch $(STAMP)

install: $(STAMP)

# constraints.txt written again from what .venv holds: every distribution but the project and
# pip (tools/freeze_constraints.py). Run it once `.venv/bin/pip install -e '.[dev]'` has moved the stack.
constraints:
	$(BIN)/python tools/freeze_constraints.py

run: $(STAMP)
	$(BIN)/ddpg-tui $(RUN_ARGS)

test: $(STAMP)
	$(BIN)/lint-imports --no-cache --no-logo
	@# Bytecode for the checkout, once: where PYTHONDONTWRITEBYTECODE is set, each of the suite's
	@# hundreds of processes would otherwise compile the project's modules again (~0.2 s each).
	$(BIN)/python -m compileall -q -j 0 app ddpg bench tests
	$(BIN)/python -m pytest -n $(TEST_WORKERS) --dist loadgroup --durations=25 $(PYTEST_ARGS)

test-fast: $(STAMP)  # the in-process tests: no CLI, training child, sweep, Ray, terminal or wheel (tests/README.md)
	$(BIN)/python -m pytest -m "not slow" $(PYTEST_ARGS)

# The benchmark harness (bench/harness.py, writes BENCHMARKS.md): e.g. BENCH_ARGS=--quick, or --help.
bench: $(STAMP)
	$(BIN)/python -m bench $(BENCH_ARGS)

# The fault soak (bench/soak.py): 20 kills of a sweep, 2 of the dashboard (~10 min on 2 cores).
soak: $(STAMP)
	$(BIN)/python -m bench.soak $(SOAK_ARGS)

soak-short: $(STAMP)  # its short mode, as a test (tests/test_soak.py): what CI runs after `make test`
	$(BIN)/python -m pytest -m soak $(PYTEST_ARGS)

clean:
	rm -rf $(VENV) runs .pytest_cache
