# Every target creates .venv and installs the package into it when missing.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test bench lint format clean gpu-check

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/superb run

test: $(STAMP)
	$(BIN)/ruff check src tests benchmarks experiments
	$(BIN)/ruff format --check src tests benchmarks experiments
	$(BIN)/python -m pytest

bench: $(STAMP)
	$(BIN)/python benchmarks/relabel.py
	$(BIN)/python benchmarks/throughput.py
	$(BIN)/python benchmarks/generation.py
	$(BIN)/python benchmarks/periodic_eval.py

lint: $(STAMP)
	$(BIN)/ruff check src tests benchmarks experiments
	$(BIN)/ruff format --check src tests benchmarks experiments

format: $(STAMP)
	$(BIN)/ruff format src tests benchmarks experiments
	$(BIN)/ruff check --fix src tests benchmarks experiments

clean:
	rm -rf $(VENV) build src/*.egg-info .pytest_cache

# The one-command device check (benchmarks/gpu.py): the gpu extra, then paper-size timings
# written to runs/gpu-check.json. On a machine without an accelerator it runs on the CPU.
gpu-check: $(STAMP)
	$(BIN)/python -m pip install --quiet -e '.[gpu]'
	$(BIN)/python benchmarks/gpu.py --out runs/gpu-check.json
