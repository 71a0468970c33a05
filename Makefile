# Two entry points, both self-contained on a fresh clone (Python 3.11+, git, make):
#   make run   — set up the virtual environment and start the operator HMI (http://127.0.0.1:8080)
#   make test  — set up the virtual environment and run the whole test suite
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin

.PHONY: setup run test lint bench clean

setup: $(VENV)/.installed

$(VENV)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $@

run: setup
	$(BIN)/dpc hmi

test: setup
	$(BIN)/ruff check engine hmi tests examples
	$(BIN)/ruff format --check engine hmi tests examples
	$(BIN)/mypy
	$(BIN)/python -m pytest -q

bench: setup
	$(BIN)/dpc bench sim

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache .ruff_cache
