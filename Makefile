# Set-up and the two everyday commands. `make demo` and `make test` create .venv on first
# use: the pinned CPU build of torch first (a plain `torch` pulls a multi-GB CUDA build),
# from PyTorch's CPU wheel index when it is reachable, else the pin alone (machines with a
# local CPU wheel), then the project with its dev extras.
VENV ?= .venv
PYTHON ?= python3
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test lint bench system-deps clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python scripts/install_torch.py
	$(BIN)/python -m pip install --quiet -e ".[dev]"
	touch $@

## demo: a headless curiosity run on the default bed (live rendering), figures + rerun recording in runs/demo
demo: $(STAMP)
	$(BIN)/lettuce-agent demo -o runs/demo   # figures in runs/demo/figures, recording runs/demo/recording.rrd

## test: lint, the import layers, the type check, then the whole test suite over two workers
test: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/lint-imports
	$(BIN)/mypy
	$(BIN)/python -m pytest -n 2

## bench: every benchmark, one table per section
bench: $(STAMP)
	$(BIN)/python scripts/bench.py

## system-deps: the Debian packages offscreen rendering needs (EGL; OSMesa as the fallback)
system-deps:
	apt-get update -qq && apt-get install -y -qq libegl1 libopengl0 libgl1-mesa-dri libosmesa6

clean:
	rm -rf $(VENV) runs
