# Every target creates or reuses .venv and installs the pinned dependencies itself.
# CONFIG picks a training preset (cpu-smoke: the small embedded default; gpu: the
# real run). OBJECTS=DIR evaluates any folder of user meshes (make eval) or
# trains on it (make train, into runs/CONFIG-DIRNAME unless RUN_DIR is given);
# POLICY=DIR evaluates that exported policy (e.g. a GPU-trained one) instead of
# the run's.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
CLI := $(VENV)/bin/second-grasp
STAMP := $(VENV)/.installed
CONFIG ?= cpu-smoke
RUN_DIR ?= runs/$(CONFIG)
OBJECTS ?=
# `make train OBJECTS=DIR` keeps its own run folder: runs/CONFIG-DIRNAME, so
# the procedural run's folder is not remade for the meshes (and back again).
TRAIN_RUN_DIR := $(if $(and $(OBJECTS),$(filter file default,$(origin RUN_DIR))),runs/$(CONFIG)-$(notdir $(abspath $(OBJECTS))),$(RUN_DIR))
POLICY ?=
ARGS ?=
PYTEST_ARGS ?=

.PHONY: help venv test train eval objects render contact ik ablate \
        bench bench-objects bench-render bench-contact bench-ik bench-env bench-train report clean

help:
	@echo "make train    # whole pipeline (objects, renders, contact maps, IK, PPO, eval) on CONFIG=$(CONFIG) (OBJECTS=DIR: on your meshes, into runs/CONFIG-DIRNAME)"
	@echo "make eval     # evaluate the exported policy of RUN_DIR (OBJECTS=DIR for your meshes, POLICY=DIR for another policy)"
	@echo "make test     # unit tests"
	@echo "make objects render contact ik   # one stage (cached)"
	@echo "make bench    # all benchmarks (bench-objects bench-render bench-contact bench-ik bench-env bench-train)"
	@echo "               # they write docs/results/ and docs/benchmarks/; ARGS=--quick: a smoke run, into runs/bench-quick/"
	@echo "make report   # RUN_DIR/report/train.{json,md} from RUN_DIR's logs (ARGS=\"--out-json docs/results/train.json --out-md docs/benchmarks/train.md\" publishes)"
	@echo "make ablate   # the paper's ablation table"
	@echo "make clean    # deletes runs/ (every run folder) and .pytest_cache"

# warp: MuJoCo Warp runs on the CPU too, so the tests check impl="warp" against
# MuJoCo C (tests/test_envs_warp.py), the path every GPU run takes.
$(STAMP): pyproject.toml Makefile
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade "pip>=24"
	$(PY) -m pip install --quiet -e ".[test,vlm,bench,warp]"
	touch $(STAMP)

venv: $(STAMP)

test: $(STAMP)
	$(PY) -m pytest -q --durations=15 $(PYTEST_ARGS) tests

train: $(STAMP)
	$(CLI) pipeline --config $(CONFIG) --run-dir $(TRAIN_RUN_DIR) $(if $(OBJECTS),--set objects.import_dir=$(OBJECTS)) $(ARGS)

eval: $(STAMP)
	$(CLI) eval --config $(CONFIG) --run-dir $(RUN_DIR) $(if $(OBJECTS),--objects $(OBJECTS)) $(if $(POLICY),--policy $(POLICY)) $(ARGS)

objects render contact ik: $(STAMP)
	$(CLI) pipeline --config $(CONFIG) --run-dir $(RUN_DIR) --until $@ $(ARGS)

ablate: $(STAMP)
	$(CLI) ablate --config $(CONFIG) --run-dir $(RUN_DIR) $(ARGS)

bench: bench-objects bench-render bench-contact bench-ik bench-env bench-train

bench-objects: $(STAMP)
	$(PY) -m second_grasp_jax.objects.bench $(ARGS)

bench-render: $(STAMP)
	$(PY) -m second_grasp_jax.contact.render_bench $(ARGS)

bench-contact: $(STAMP)
	$(PY) -m second_grasp_jax.contact.bench $(ARGS)

bench-ik: $(STAMP)
	$(PY) -m second_grasp_jax.ik.bench $(ARGS)

bench-env: $(STAMP)
	$(PY) -m second_grasp_jax.envs.bench $(ARGS)

bench-train: $(STAMP)
	$(PY) -m second_grasp_jax.train.bench $(ARGS)

report: $(STAMP)
	$(PY) -m second_grasp_jax.train.report $(RUN_DIR) $(ARGS)

clean:
	rm -rf runs .pytest_cache
