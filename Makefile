# The two commands of the README's quickstart:
#   make demo   set up .venv (if needed) and run drivelog's main job on the built-in simulator
#   make test   set up .venv (if needed) and run the checks and the test suite (what CI runs)
# The exact torch pin lives in constraints.txt, used by every install below.

PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.drivelog-installed
DEMO_DIR ?= demo-out

.PHONY: demo test lint typecheck pytest bench clean

$(STAMP): pyproject.toml constraints.txt
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -c constraints.txt -e '.[dev]'
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/drivelog demo -o $(DEMO_DIR)

test: lint typecheck pytest

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

typecheck: $(STAMP)
	$(BIN)/mypy

# two workers (pytest-xdist), a test module to a worker so that its shared fixtures are built once;
# `.venv/bin/python -m pytest tests/PATH` runs a part in one process
pytest: $(STAMP)
	$(BIN)/python -m pytest -n 2 --dist loadscope

clean:
	rm -rf $(VENV) $(DEMO_DIR) .pytest_cache .mypy_cache .ruff_cache
