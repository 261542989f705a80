# arbiter-toolbox: every target creates .venv on first use and installs the package into it.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
# Headless plotting everywhere, and no stray bytecode in the tree.
export MPLBACKEND := Agg
export PYTHONDONTWRITEBYTECODE := 1

.PHONY: help install report test lint types pytest check docs bench clean

help:  ## list the targets
	@grep -E '^[a-z]+:.*##' $(MAKEFILE_LIST) | sed 's/:.*## /\t/'

# The live page's 3-D view: Three.js from the npm registry at a pinned version, unpacked
# into a git-ignored folder that `arbiter serve` serves itself (never a CDN). Without npm
# (or offline) the install goes on: the page says Three.js is missing, the 2-D view works.
THREE_VERSION := 0.170.0
THREE_DIR     := toolbox/serve/vendor
THREE_STAMP   := $(THREE_DIR)/.three-$(THREE_VERSION)

$(THREE_STAMP):
	@if command -v npm >/dev/null 2>&1; then \
	  mkdir -p $(THREE_DIR) && cd $(THREE_DIR) && rm -rf three.new && mkdir three.new && \
	  if npm pack --silent three@$(THREE_VERSION) >/dev/null && \
	    tar -xzf three-$(THREE_VERSION).tgz -C three.new --strip-components=1 \
	      package/build/three.module.min.js package/package.json package/LICENSE; then \
	    rm -rf three .three-* && mv three.new three && touch .three-$(THREE_VERSION); \
	  else \
	    echo "make: npm pack three@$(THREE_VERSION) failed: the live page's 3-D view is left out"; \
	  fi; \
	  rm -rf three.new three-$(THREE_VERSION).tgz; \
	else \
	  echo "make: npm not found: the live page's 3-D view (Three.js) is left out; the 2-D view works"; \
	fi

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

install: $(STAMP) $(THREE_STAMP)  ## create .venv and install the toolbox with its dev tools (and Three.js, with npm)

report: $(STAMP)  ## regenerate every report in reports/
	$(BIN)/arbiter report all

test: lint pytest check docs  ## lint and types, the tests, the regression check of reports/, the docs

lint: $(VENV)/.docs  ## ruff (lint and format), mypy, and numpydoc's validation of the public docstrings
	$(BIN)/ruff check toolbox analysis tests bench examples docs
	$(BIN)/ruff format --check toolbox analysis tests bench examples docs
	$(BIN)/mypy
	$(BIN)/python docs/apicheck.py

types: $(STAMP)  ## mypy alone
	$(BIN)/mypy

pytest: $(STAMP) $(THREE_STAMP)  ## the test suite (with Three.js, where npm can fetch it: the live page's 3-D test draws)
	$(BIN)/pytest -q

check: $(STAMP)  ## regenerate every report in memory and compare its numbers and text with reports/
	$(BIN)/arbiter report all --check

$(VENV)/.bench: $(STAMP)
	$(BIN)/python -m pip install --quiet -e '.[dev,bench]'
	touch $(VENV)/.bench

$(VENV)/.docs: $(STAMP)
	$(BIN)/python -m pip install --quiet -e '.[dev,docs]'
	touch $(VENV)/.docs

# Warnings are errors; every example of examples/ runs during the build (sphinx-gallery
# reruns only the examples that changed); -E rereads every source, so that a new page's
# autosummary stubs are generated in an incremental build too.
docs: $(VENV)/.docs  ## the HTML documentation (installs the optional docs group); open docs/_build/html/index.html
	$(BIN)/sphinx-build -b html -E -W --keep-going -q docs docs/_build/html

bench: $(VENV)/.bench  ## benchmarks beside IR-SIM (installs the optional bench group); bench/results.json
	$(BIN)/python -m bench

clean:  ## remove the virtual environment and caches
	rm -rf $(VENV) .pytest_cache .mypy_cache .ruff_cache .hypothesis
	rm -rf docs/_build docs/api/generated docs/auto_examples docs/gen_modules docs/sg_execution_times.rst
	rm -rf "$${XDG_CACHE_HOME:-$$HOME/.cache}/arbiter-toolbox"
