# Quick start: `make demo` and `make test`. Each creates .venv from nothing with python3.11 (or python3).
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
DEV_STAMP := $(VENV)/.installed-dev

.PHONY: demo test lint install clean ocp-venv test-ocp

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

$(STAMP): pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e .
	touch $@

$(DEV_STAMP): pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	touch $@ $(STAMP)

# `upright recover` needs crocoddyl, whose wheels are built against one Pinocchio release: its own venv.
OCP_VENV := .venv-ocp
OCP_STAMP := $(OCP_VENV)/.installed
OCP_PINS := pin==4.0.0 libpinocchio==4.0.0 crocoddyl==3.2.1 libcrocoddyl==3.2.1

$(OCP_STAMP): pyproject.toml
	$(PYTHON) -m venv $(OCP_VENV)
	$(OCP_VENV)/bin/python -m pip install --quiet --upgrade pip
	$(OCP_VENV)/bin/python -m pip install --quiet -e . 'pytest>=8.0'
	$(OCP_VENV)/bin/python -m pip install --quiet --no-deps $(OCP_PINS)
	touch $@

ocp-venv: $(OCP_STAMP)

test-ocp: $(OCP_STAMP)
	$(OCP_VENV)/bin/python -m pytest tests/test_recovery_ocp.py tests/test_cli.py::test_recover_says_in_one_line_what_it_needs_or_what_it_did

install: $(STAMP)

demo: $(STAMP)
	$(BIN)/upright run wall --out runs/wall --overwrite

test: $(DEV_STAMP)
	$(BIN)/python -m pytest

lint: $(DEV_STAMP)
	$(BIN)/ruff check src tests
	$(BIN)/mypy

clean:
	rm -rf $(VENV) $(OCP_VENV) runs build src/*.egg-info .pytest_cache .mypy_cache .ruff_cache
