# The README's two commands, `make train ENV=static_maze` and `make test`, set everything up.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
ENV ?= static_maze
# Training options passed through when set (see `python -m irm_nav.train --help`).
TRAIN_VARS := ENV ALGO SEED STEPS NUM_ENVS PRESET OUT
TRAIN_ARGS := $(foreach v,$(TRAIN_VARS),$(if $($(v)),$(v)=$($(v)))) $(ARGS)
# `make evaluate RUN=runs/<run>` and `make render RUN=...` (ENV is left out: it has a
# default here, and evaluate would take it as the env the run must have been trained on).
RUN_ARGS := $(if $(RUN),RUN=$(RUN)) $(if $(ALGO),ALGO=$(ALGO)) $(ARGS)

.PHONY: install test test-fast train evaluate sweep render bench scenes clean

install: $(VENV)/.installed

# uv installs what pip would (the same resolution of pyproject.toml's bounds) in a fraction of
# its time: it fetches, unpacks and byte-compiles in parallel; pip stays in the venv for users
UV_INSTALL := $(PY) -m uv pip install -q --python $(PY) --compile-bytecode
$(VENV)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q uv
	$(UV_INSTALL) -e '.[test]'
	touch $@

# the tests also run a sweep on a local Ray instance (the `distributed` extra) and export and
# replay a policy (the `deploy` extra)
$(VENV)/.installed-distributed: $(VENV)/.installed
	$(UV_INSTALL) -e '.[test,distributed,deploy]'
	touch $@

# two workers (pytest-xdist): XLA compiles a program on one core, so one pytest process
# leaves the second core of CI's machine idle; tests/conftest.py groups what shares a fixture.
# The tests' compiled programs persist between runs in TEST_CACHE (JAX's cache keys a program
# by its code, options and versions), so a rerun after an edit compiles only what changed;
# the 25 slowest tests are listed at the end (where the suite's time goes).
TEST_CACHE ?= $(HOME)/.cache/irm_nav/jax-tests
test: install $(VENV)/.installed-distributed
	JAX_PLATFORMS=cpu JAX_COMPILATION_CACHE_DIR=$(TEST_CACHE) $(PY) -m pytest -q -n 2 --dist loadgroup --no-loadscope-reorder --durations=25 tests

# the unit and oracle tests: no training run, sweep, subprocess or whole test episodes (the tests marked slow); the loop while editing
test-fast: install $(VENV)/.installed-distributed
	JAX_PLATFORMS=cpu JAX_COMPILATION_CACHE_DIR=$(TEST_CACHE) $(PY) -m pytest -q -n 2 --dist loadgroup --no-loadscope-reorder --durations=25 -m "not slow" tests

train: install
	$(PY) -m irm_nav.train $(TRAIN_ARGS)

evaluate: install
	$(PY) -m experiments.evaluate $(RUN_ARGS)

# `make sweep ARGS=--quick` for the CPU smoke run; see `python -m experiments.sweep --help`.
sweep: install
	$(PY) -m experiments.sweep $(ARGS)

render: install
	$(PY) -m experiments.render $(RUN_ARGS)

bench: install
	$(PY) -m experiments.bench $(ARGS)

# every registered scene (irm_nav/envs/__init__.py), and procedural_maze's held-out mazes
scenes: install
	JAX_PLATFORMS=cpu $(PY) -m experiments.show_scene ENV=all
	JAX_PLATFORMS=cpu $(PY) -m experiments.show_scene ENV=procedural_maze env.layouts=test OUT=docs/images/procedural_maze_test.png

clean:
	rm -rf $(VENV) *.egg-info
