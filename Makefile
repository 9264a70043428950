# Two entry points: `make demo` and `make test`. Both create or refresh .venv themselves.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
export MUJOCO_GL ?= egl
export PYOPENGL_PLATFORM ?= egl

.PHONY: demo test lint bench-solver bench-metaworld readme-tables clean-venv

$(STAMP): pyproject.toml Makefile scripts/ensure-system-packages.sh
	@scripts/ensure-system-packages.sh
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[dev]'
	@touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/geomanip demo --out runs/demo

test: $(STAMP)
	$(VENV)/bin/ruff check src tests benchmarks
	$(VENV)/bin/mypy
	$(VENV)/bin/pytest -q

lint: $(STAMP)
	$(VENV)/bin/ruff check src tests benchmarks
	$(VENV)/bin/mypy

bench-solver: $(STAMP)
	$(VENV)/bin/geomanip bench solver --out benchmarks/results/solver.json

bench-metaworld: $(STAMP)
	$(VENV)/bin/geomanip bench metaworld --out benchmarks/results/metaworld.json

readme-tables: $(STAMP)
	$(VENV)/bin/geomanip bench readme

clean-venv:
	rm -rf $(VENV)
