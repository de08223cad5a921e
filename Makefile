# atg: the README's two commands are `make demo` and `make test`.
SHELL := /bin/bash
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
# uv installs the locked versions (uv.lock); it lives in its own small venv inside .venv, so
# that syncing .venv, which removes whatever the lock does not name, leaves it alone.
UV_VERSION := 0.13.15
UV := $(VENV)/.uv/bin/uv
export UV_PROJECT_ENVIRONMENT := $(VENV)
# uv trusts the system's certificate store (as pip and curl do) and never downloads an
# interpreter: .venv's own Python is the one synced.
export UV_SYSTEM_CERTS := 1
export UV_PYTHON_DOWNLOADS := never
export MUJOCO_GL ?= egl
# Installed packages get their bytecode at install: without it every service, worker and test
# process of a fresh clone recompiles fastapi, sqlalchemy, scipy... from source on import.
export UV_COMPILE_BYTECODE := 1

.PHONY: install lock demo test test-fast test-cpu test-slow screenshots lint bench experiments clean

$(UV):
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(PY) -m venv $(VENV)/.uv
	$(VENV)/.uv/bin/python -m pip install --quiet uv==$(UV_VERSION)

# Exactly the locked versions, the project itself editable, every extra (dev, postgres).
$(STAMP): pyproject.toml uv.lock | $(UV)
	$(UV) sync --frozen --all-extras --python $(BIN)/python
	touch $(STAMP)

install: $(STAMP)

# What `make demo` needs: the runtime dependencies only (no dev or postgres extras), so a fresh
# clone's demo does not wait for mypy, playwright and the rest to install and compile. Inexact:
# it never removes what `make install` added.
RUN_STAMP := $(VENV)/.installed-run
$(RUN_STAMP): pyproject.toml uv.lock | $(UV)
	$(UV) sync --frozen --inexact --python $(BIN)/python
	touch $(RUN_STAMP)

# After editing the dependencies in pyproject.toml: re-resolve uv.lock, then `make install`.
lock: | $(UV)
	$(UV) lock --python $(BIN)/python

demo: $(RUN_STAMP)
	$(BIN)/atg-worker demo

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy

# The whole suite (everything but -m slow), then the recorded values again under another CPU's
# kernels (test-cpu): a test that would fail on another machine fails here. A test that hangs
# fails after 10 minutes, far beyond any test's own time, instead of holding CI until it is
# killed; the 20 slowest are listed at the end. Two worker processes (pytest-xdist), one per
# core, each test file on one of them (its module fixtures built once); each worker has its own
# PostgreSQL database (tests/conftest.py).
# Schemathesis gives all its API cases one node id, which pytest-xdist runs once: that file
# runs after, in one process.
PYTEST_BOUNDS := --timeout=600 --durations=20
PYTEST_WORKERS := -n 2 --dist loadfile
ONE_PROCESS_TESTS := tests/service/test_schemathesis.py
test: $(STAMP) lint
	$(BIN)/python -m pytest -m "not slow" -q $(PYTEST_WORKERS) $(PYTEST_BOUNDS) \
	  --ignore=$(ONE_PROCESS_TESTS)
	$(BIN)/python -m pytest -m "not slow" -q --timeout=600 $(ONE_PROCESS_TESTS)
	$(MAKE) --no-print-directory test-cpu

# Values recorded on another machine (-m recorded) under OpenBLAS's Prescott kernels, which
# round differently from this CPU's own (the README's "Tests" section).
test-cpu: $(STAMP)
	OPENBLAS_CORETYPE=Prescott $(BIN)/python -m pytest -m recorded -q --timeout=600

# Under 2 minutes on 2 cores: the pure, db, service and UI-page tests and representative sim
# tests (servo maths and loop, sensor, scene, IK, vision, slides, the demonstration, trials in
# the scene). Left out, by measured duration: the crash/chaos/load runs, end-to-end worker
# processes, fuzzing, the browser and docs page, schemathesis, the worker protocol and the sim
# files that run the object library, experiments, identification, calibration, replanning,
# the slide retry, start set-ups, pushes and topples; the dependency, CI-skip and compose
# checks; live-server, stateful-lease and log-scanning runs.
FAST_LEAVES_OUT := tests/reliability tests/e2e tests/fuzz tests/service/ui/test_browser.py \
  tests/service/test_app.py tests/service/test_schemathesis.py \
  tests/service/operations/test_trials.py tests/service/test_cli.py \
  tests/sim_worker/remote/test_worker.py tests/sim_worker/cli/test_experiment.py \
  tests/sim_worker/trial/test_identify.py tests/sim_worker/trial/test_calibration_body.py \
  tests/e2e/test_objects.py tests/sim_worker/trial/test_execute_replan.py \
  tests/sim_worker/actions/test_topple.py tests/sim_worker/sim/test_object_mjcf.py \
  tests/sim_worker/trial/test_slides_guard_retry.py tests/sim_worker/trial/test_filters.py \
  tests/sim_worker/objects/test_lookalike.py tests/sim_worker/actions/test_push.py \
  tests/sim_worker/trial/test_start_setup.py tests/test_dependencies.py tests/test_ci_skips.py \
  tests/test_compose.py
FAST_DESELECTS := \
  tests/security/test_api_security.py::test_the_token_never_appears_in_the_service_or_worker_logs
test-fast: $(STAMP)
	$(BIN)/python -m pytest -m "not slow" -q $(addprefix --ignore=,$(FAST_LEAVES_OUT)) \
	  $(addprefix --deselect=,$(FAST_DESELECTS))

# Regenerates the committed screenshots (docs/images/ui/*.png, docs/images/docs-page.png);
# every other run of these tests writes them into a tmp folder.
screenshots: $(STAMP)
	ATG_TEST_SCREENSHOTS=docs/images $(BIN)/python -m pytest -q \
	  tests/service/ui/test_browser.py tests/service/test_app.py

test-slow: $(STAMP)
	$(BIN)/python -m pytest -m slow -q

# Each benchmark prints one JSON line last. `make bench` runs them all (about 15 minutes).
BENCHMARKS := planner identify scene sensor cloud_centre servo false_convergence service roa load routes
bench: $(STAMP)
	@set -e; for b in $(BENCHMARKS); do echo "== benchmarks.$$b"; $(BIN)/python -m benchmarks.$$b; done

# The paper's section 5 regenerated under both noise profiles, side by side: regions of
# attraction (relative, object, post-slide) and the 72-case convergence test in both servo
# modes; rewrites docs/results.md and docs/images/. Then the object library's pictures
# (docs/objects.md) and per-object targets (issue 13), and the identification experiments
# (issue 14: identify, and identify-then-manipulate) on their own service: each its own
# section of results.md. Last, the grasp experiment on the Fetch (issue 26: 100 trials of each
# library object, realistic) on its own service: its section of results.md. About 38 minutes
# in all on 2 cores before the grasp experiment (measured with a test run beside it); the
# grasp experiment's own time is in its section and in docs/decisions/0046-grasp-trials.md.
experiments: $(STAMP)
	$(BIN)/atg-worker experiment all --out atg-output/experiments --docs docs --workers 2 \
	  --profiles ideal,realistic --modes probe-gn,paper --grid-size 17 \
	  --realistic-grid-size 11 --post-slide-grid-size 11 --roa-max-iterations 200 \
	  --max-iterations 1000 --paper-max-iterations 200 --paper-grid-size 9 \
	  --half-range hand-beside-tool/relative=0.12
	$(BIN)/atg-worker objects --write-docs docs
	$(BIN)/atg-worker object-targets --docs docs
	$(BIN)/atg-worker experiment identification --local --out atg-output/identification \
	  --docs docs --workers 2 --seeds-per-object 5 --noise-profile realistic --quiet \
	  --trial-kind identify,identify-then-manipulate
	$(BIN)/atg-worker experiment grasp --out atg-output/grasp --docs docs --workers 2 \
	  --trials 100 --noise-profile realistic --quiet

clean:
	rm -rf $(VENV) .pytest_cache .mypy_cache .ruff_cache
