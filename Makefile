# streammotp: every target sets itself up (a .venv with pinned dependencies) on first use.
SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
# torch comes from a local wheel directory (CPU build) when present, else from PyTorch's CPU index,
# so pip never resolves a multi-GB CUDA build by accident.
TORCH_WHEELS ?= /opt/wheels
TORCH_INDEX ?= https://download.pytorch.org/whl/cpu
FIND_LINKS := $(if $(wildcard $(TORCH_WHEELS)),--find-links $(TORCH_WHEELS),)
TORCH_SOURCE := $(if $(wildcard $(TORCH_WHEELS)),$(FIND_LINKS),--index-url $(TORCH_INDEX))
SWEEP ?= slice_memory
NPROC ?= 2
ARGS ?=

.PHONY: setup demo test test-fast bench sweep train-ddp ui clean

$(STAMP): pyproject.toml requirements.lock
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q $(TORCH_SOURCE) torch==2.13.0
	$(BIN)/pip install -q $(FIND_LINKS) -r requirements.lock
	$(BIN)/pip install -q --no-deps -e .
	touch $(STAMP)

setup: $(STAMP)

demo: setup
	$(BIN)/python -m streammotp.demo $(ARGS)

# One intra-op thread per test process: two xdist workers already fill the 2 cores, and OpenMP threads
# spin-waiting on busy cores make torch 10-20x slower.
TEST_ENV := OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 MLFLOW_DISABLE_TELEMETRY=true

test: setup
	$(TEST_ENV) $(BIN)/python -m pytest -n 2 --dist loadgroup -q $(ARGS)

test-fast: setup
	$(TEST_ENV) $(BIN)/python -m pytest -n 2 --dist loadgroup -q -m "not slow" $(ARGS)

bench: setup
	$(BIN)/python -m bench $(ARGS)

sweep: setup
	$(BIN)/python -m streammotp.experiments.sweep $(SWEEP) $(ARGS)

train-ddp: setup
	bash launch/ddp.sh $(NPROC) $(ARGS)

# The embedded MLflow store of motp-train (paths.root = STREAMMOTP_HOME, else this folder).
MLFLOW_HOME := $(or $(STREAMMOTP_HOME),$(CURDIR))
ui: setup
	$(BIN)/mlflow ui --host 127.0.0.1 --port 5000 --backend-store-uri sqlite:///$(MLFLOW_HOME)/mlflow.db --default-artifact-root $(MLFLOW_HOME)/mlartifacts

clean:
	rm -rf $(VENV) .pytest_cache
