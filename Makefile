# arbiter-toolbox: every target creates .venv on first use and installs the package into it.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
# Headless plotting everywhere, and no stray bytecode in the tree.
export MPLBACKEND := Agg
export PYTHONDONTWRITEBYTECODE := 1

.PHONY: help install report test lint types pytest check bench clean

help:  ## list the targets
	@grep -E '^[a-z]+:.*##' $(MAKEFILE_LIST) | sed 's/:.*## /\t/'

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

install: $(STAMP)  ## create .venv and install the toolbox with its dev tools

report: $(STAMP)  ## regenerate every report in reports/
	$(BIN)/arbiter report all

test: lint pytest check  ## lint and types, the tests, and the regression check of reports/

lint: $(STAMP)  ## ruff (lint and format) and mypy
	$(BIN)/ruff check toolbox analysis tests bench
	$(BIN)/ruff format --check toolbox analysis tests bench
	$(BIN)/mypy

types: $(STAMP)  ## mypy alone
	$(BIN)/mypy

pytest: $(STAMP)  ## the test suite
	$(BIN)/pytest -q

check: $(STAMP)  ## regenerate every report in memory and compare its numbers and text with reports/
	$(BIN)/arbiter report all --check

$(VENV)/.bench: $(STAMP)
	$(BIN)/python -m pip install --quiet -e '.[dev,bench]'
	touch $(VENV)/.bench

bench: $(VENV)/.bench  ## benchmarks beside IR-SIM (installs the optional bench group); bench/results.json
	$(BIN)/python -m bench

clean:  ## remove the virtual environment and caches
	rm -rf $(VENV) .pytest_cache .mypy_cache .ruff_cache .hypothesis
