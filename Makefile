# potatodem: set-up, the demo on the bundled dataset, tests and lint.
# `make demo` and `make test` each do the whole set-up on a fresh machine.

PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.potatodem-installed
PRESET ?= quick
DATASET ?= dutch15
OUT    ?= potatodem-results
SUDO   := $(shell [ "$$(id -u)" = 0 ] || echo sudo)

.PHONY: setup liggghts demo test smoke lint format clean restitution benchmark

setup: liggghts $(STAMP)

# LIGGGHTS 3.8.0 from Debian's package, only when no liggghts is on PATH.
liggghts:
	@if command -v liggghts >/dev/null 2>&1; then \
	  echo "liggghts: $$(command -v liggghts)"; \
	else \
	  echo "installing LIGGGHTS (Debian package liggghts)"; \
	  export DEBIAN_FRONTEND=noninteractive; \
	  $(SUDO) apt-get install -y --no-install-recommends liggghts libegl-mesa0 \
	    || { $(SUDO) apt-get update && $(SUDO) apt-get install -y --no-install-recommends liggghts libegl-mesa0; }; \
	fi

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e ".[dev]"
	touch $(STAMP)

# The main job on the bundled dataset.
demo: setup
	$(BIN)/potatodem calibrate restitution --pair tuber-steel --dataset $(DATASET) \
	  --preset $(PRESET) --out $(OUT)/$(DATASET)

# Batch stages (same run store, finished runs are reused).
restitution: setup
	$(BIN)/potatodem calibrate restitution --pair tuber-steel --dataset $(DATASET) \
	  --preset $(PRESET) --out $(OUT)/$(DATASET)

test: setup
	$(BIN)/python -m pytest

# Only the tests that run the real LIGGGHTS binary on small decks.
smoke: setup
	$(BIN)/python -m pytest -m liggghts

lint: setup
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

format: setup
	$(BIN)/ruff format .
	$(BIN)/ruff check --fix .

benchmark: setup
	$(BIN)/python benchmarks/overhead.py --preset $(PRESET)

clean:
	rm -rf $(OUT) .pytest_cache .ruff_cache build dist
