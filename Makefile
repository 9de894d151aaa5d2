# tips_gym: set-up, demo, checks and docs.  GNU make.
#
#   make demo    create .venv, install, teach CartPole-v1 headless, evaluate
#   make test    install, then lint, types, docs build and tests
#   make bench   time the wrapper (writes bench.json)
#   make docs    serve the documentation on http://127.0.0.1:8000
#   make clean   remove build artefacts (keeps .venv and runs/)

PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

# One folder per `make demo`, fixed once when make reads this file, so that
# teach and evaluate use the same run and an earlier demo is never overwritten.
DEMO_RUN := runs/demo-$(shell date +%Y%m%d-%H%M%S)

# No screen needed: MuJoCo and PyOpenGL render offscreen through OSMesa,
# pygame uses SDL's dummy video driver, matplotlib writes files only.
# OSMesa (Debian libosmesa6) is used when installed; .ci/run installs it.
HEADLESS_TARGETS := demo test bench
HAVE_OSMESA := $(shell ldconfig -p 2>/dev/null | grep -q libOSMesa && echo yes)
ifeq ($(HAVE_OSMESA),yes)
$(HEADLESS_TARGETS): export MUJOCO_GL := osmesa
$(HEADLESS_TARGETS): export PYOPENGL_PLATFORM := osmesa
endif
$(HEADLESS_TARGETS): export SDL_VIDEODRIVER := dummy
$(HEADLESS_TARGETS): export MPLBACKEND := Agg

# Keep mkdocs-material's end-of-life banner out of the build output.
test docs: export NO_MKDOCS_2_WARNING := 1

.DEFAULT_GOAL := help

.PHONY: help install demo test bench docs clean

help:
	@echo "make demo    create $(VENV), install, teach CartPole-v1 (10 episodes, simulated"
	@echo "             non-expert teacher, headless, the policy evaluated alone after each"
	@echo "             episode) into runs/demo-<time>, then evaluate"
	@echo "make test    install, then ruff, mypy, mkdocs build --strict and pytest"
	@echo "make bench   time the wrapper per step (writes bench.json)"
	@echo "make docs    serve the documentation locally"
	@echo "make clean   remove build artefacts (keeps $(VENV) and runs/)"

# The virtual environment and the editable install, redone when pyproject.toml changes.
$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -e '.[dev]'
	touch $@

install: $(STAMP)

demo: $(STAMP)
	$(BIN)/tips-gym teach CartPole-v1 --teacher non_expert --episodes 10 --seed 0 --eval-episodes 5 --out $(DEMO_RUN)
	$(BIN)/tips-gym evaluate $(DEMO_RUN) --episodes 10

test: $(STAMP)
	$(BIN)/ruff check tips_gym tests examples
	$(BIN)/mypy
	$(BIN)/mkdocs build --strict --quiet --site-dir build/site
	$(BIN)/pytest

bench: $(STAMP)
	$(BIN)/tips-gym bench --out bench.json

docs: $(STAMP)
	$(BIN)/mkdocs serve

clean:
	rm -rf build dist site .pytest_cache .mypy_cache .ruff_cache *.egg-info
	find . -path ./$(VENV) -prune -o -path ./runs -prune -o \
		-type d -name __pycache__ -exec rm -rf {} +
