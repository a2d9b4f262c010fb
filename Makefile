# Two entry points (see README): `make run` and `make test`. Both create the project-local
# virtual environment on first use. torch 2.13.0 (CPU) goes in first so the project's
# torch range is already satisfied and pip never pulls a multi-GB CUDA build.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
TORCH_SPEC ?= torch==2.13.0

.PHONY: install run lint test clean

install: $(VENV)/.installed

$(VENV)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet "$(TORCH_SPEC)"
	$(PY) -m pip install --quiet -e ".[dev]"
	touch $@

run: install
	$(VENV)/bin/activepusher sweep quick

# lint and type check first (seconds), then the suite (minutes); settings in pyproject.toml
lint: install
	$(PY) -m ruff check .
	$(PY) -m mypy

# two pytest workers (pytest-xdist); the tests that start Ray run one after another on one of
# them (tests/conftest.py). TEST_WORKERS=0 runs everything in this one process.
TEST_WORKERS ?= 2

test: lint
	$(PY) -m pytest -n $(TEST_WORKERS) --dist loadgroup

clean:
	rm -rf $(VENV) results/*
