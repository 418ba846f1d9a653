# samenav — one command for each thing a user does.
PY ?= python
PROFILE ?= smoke
SEEDS ?=
# more reproduce options, e.g. ARGS="jobs=2 tables=[balance]" (docs/tables.md)
ARGS ?=

.PHONY: install test lint bench reproduce-tables world clean

# A torch that is already installed (e.g. a user's CUDA build) is kept; otherwise the CPU build 2.13.0.
install:
	$(PY) -c "import torch" 2>/dev/null || $(PY) -m pip install "torch==2.13.0"
	$(PY) -m pip install -e ".[dev]"

test:
	$(PY) -m pytest

lint:
	$(PY) -m ruff check src tests benchmarks

bench:
	$(PY) benchmarks/run.py

reproduce-tables:
	$(PY) -m samenav.tables.reproduce profile=$(PROFILE) $(if $(SEEDS),seeds=[$(SEEDS)],) $(ARGS)

world:
	$(PY) -m samenav.world preset=small

clean:
	rm -rf outputs multirun .pytest_cache
