# The two entry points of the README (demo, test). Each makes the local virtual environment it needs.
PYTHON ?= python3.11
VENV := .venv
STAMP := $(VENV)/.installed
TEST_STAMP := $(VENV)/.installed-test
MODELS := models/pilot
TASKS := fetch_tool table_assembly false_belief
# `make models` retrains from scratch; `make models TRAIN_FLAGS=` resumes interrupted runs instead.
TRAIN_FLAGS ?= --no-resume
export MUJOCO_GL ?= egl
# Python writes its bytecode caches as it does by default, also where the environment says not to
# (PYTHONDONTWRITEBYTECODE=1 here): the installs compile nothing up front, so without the caches
# every process compiled every module it imported, on every run (a session worker's imports took
# 13 s instead of 4 s).
unexport PYTHONDONTWRITEBYTECODE

.PHONY: demo test lint previews models

# The demo needs the package only; the tests add their tools and Ray (the optional cluster extra).
# tools/install.py installs what pip would (the same versions, from pip's configured indexes)
# with uv, without byte-compiling up front: 22 s on a fresh clone here where pip took 74 s. It
# falls back to `pip install --no-compile` where uv cannot be had.
$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(VENV)/bin/python tools/install.py -e .
	touch $(STAMP)

$(TEST_STAMP): $(STAMP)
	$(VENV)/bin/python tools/install.py -e '.[test,cluster]'
	touch $(TEST_STAMP)

# The pilot study on the shipped models (nothing is trained); prints where the recordings and the
# report are and the command that opens them in the viewer.
demo: $(STAMP)
	$(VENV)/bin/leapt-study run protocols/pilot.toml --models $(MODELS)

# two workers (the machine's two cores), one test file per worker at a time: a file's module fixtures stay shared
TEST_WORKERS ?= 2
test: $(TEST_STAMP)
	$(VENV)/bin/pytest -rs -n $(TEST_WORKERS) --dist loadfile

lint: $(TEST_STAMP)
	$(VENV)/bin/ruff check .

previews: $(STAMP)
	$(VENV)/bin/leapt-study tasks preview --task all

# Retrain every shipped model with the pilot preset's fixed seeds, then rewrite models/pilot
# (weights and sidecars). Datasets and training checkpoints go to the ignored data/ and checkpoints/.
models: $(STAMP)
	# classifiers first: `train` ends with a check table that reads the posterior reconstructions with them
	$(VENV)/bin/leapt-study classifiers train --task all --out checkpoints/classifiers --quiet
	set -e; for t in $(TASKS); do \
	  $(VENV)/bin/leapt-study collect --task $$t --seed 0 --out data/$$t; \
	  $(VENV)/bin/leapt-study train --preset pilot --task $$t --data data/$$t --out checkpoints/$$t $(TRAIN_FLAGS); \
	done
	$(VENV)/bin/leapt-study models export --from checkpoints --out $(MODELS) --task all
	$(VENV)/bin/leapt-study models verify --models $(MODELS)
