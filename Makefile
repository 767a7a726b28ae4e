# The README's two commands, `make train ENV=static_maze` and `make test`, set everything up.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
ENV ?= static_maze
# Training options passed through when set (see `python -m irm_nav.train --help`).
TRAIN_VARS := ENV ALGO SEED STEPS NUM_ENVS PRESET OUT
TRAIN_ARGS := $(foreach v,$(TRAIN_VARS),$(if $($(v)),$(v)=$($(v)))) $(ARGS)

.PHONY: install test train bench scenes clean

install: $(VENV)/.installed

$(VENV)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[test]'
	touch $@

test: install
	JAX_PLATFORMS=cpu $(PY) -m pytest -q tests

train: install
	$(PY) -m irm_nav.train $(TRAIN_ARGS)

bench: install
	$(PY) -m experiments.bench $(ARGS)

scenes: install
	for s in static_maze random_boxes empty; do JAX_PLATFORMS=cpu $(PY) -m experiments.show_scene ENV=$$s; done

clean:
	rm -rf $(VENV) *.egg-info
