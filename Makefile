# demotape developer entry points. Each target bootstraps .venv on first use (idempotent).
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.demotape-installed
# torch first and pinned: a bare torch requirement pulls a multi-GB CUDA build; 2.13.0 is the CPU wheel.
TORCH  := torch==2.13.0

.PHONY: demo test lint bench clean

$(STAMP): pyproject.toml
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check $(TORCH)
# ray too: the executor tests run a Ray local cluster (they skip, saying why, where Ray is missing); gym: the
# Gymnasium env tests (tests/lab/test_gym.py).
	$(BIN)/python -m pip install --quiet --disable-pip-version-check -e '.[dev,ray,gym]'
	@touch $(STAMP)

## demo: the quickstart: record, slice, train, deploy, replay and view on the sim default (a few minutes)
demo: $(STAMP)
	$(BIN)/demotape quickstart --out quickstart --force

## test: run the test suite
test: $(STAMP)
	$(BIN)/python -m pytest -q --durations=25

## lint: ruff and mypy on the library code
lint: $(STAMP)
	$(BIN)/ruff check demotape robot recorder dataset trainer player lab tests benchmarks tools
	$(BIN)/mypy demotape robot recorder dataset trainer player lab

## bench: the benchmarks (each records its own 20-minute session; several minutes in all)
bench: $(STAMP)
	$(BIN)/python benchmarks/record_speed.py
	$(BIN)/python benchmarks/crash_loss.py
	$(BIN)/python benchmarks/slice_speed.py
	$(BIN)/python benchmarks/lerobot_export_speed.py
	$(BIN)/python benchmarks/loader_speed.py
	$(BIN)/python benchmarks/infer_speed.py
	$(BIN)/python benchmarks/train_speed.py
	$(BIN)/python benchmarks/view_speed.py
	$(BIN)/python benchmarks/gym_step.py

clean:
	rm -rf $(VENV) recordings quickstart .pytest_cache
