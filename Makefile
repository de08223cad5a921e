# atg: the README's two commands are `make demo` and `make test`.
SHELL := /bin/bash
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
export MUJOCO_GL ?= egl
export PYTHONDONTWRITEBYTECODE := 1

.PHONY: install demo test test-slow lint bench experiments clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev,bench,postgres]'
	touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	$(BIN)/atg-worker demo

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy

test: $(STAMP) lint
	$(BIN)/python -m pytest -m "not slow" -q

test-slow: $(STAMP)
	$(BIN)/python -m pytest -m slow -q

# Each benchmark prints one JSON line last. `make bench` runs them all (about 15 minutes).
BENCHMARKS := planner identify scene servo service roa load
bench: $(STAMP)
	@set -e; for b in $(BENCHMARKS); do echo "== benchmarks.$$b"; $(BIN)/python -m benchmarks.$$b; done

# The paper's section 5 regenerated (about 15 minutes here): regions of attraction and the
# 72-case convergence test in both servo modes; rewrites docs/results.md and docs/images/.
experiments: $(STAMP)
	$(BIN)/atg-worker experiment all --out atg-output/experiments --docs docs --workers 2 \
	  --modes probe-gn,paper --grid-size 17 --roa-max-iterations 200 --max-iterations 1000 \
	  --paper-max-iterations 200 --paper-grid-size 9 --half-range hand-beside-tool/relative=0.12

clean:
	rm -rf $(VENV) .pytest_cache .mypy_cache .ruff_cache
