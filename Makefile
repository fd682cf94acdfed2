# Quick start: `make paper` and `make test`. Both create .venv on first use.
# `make test` runs the whole suite (what CI runs); `make quick` (or a plain `pytest`) leaves out
# the long studies marked `slow`.
PYTHON ?= $(shell command -v python3.11 2>/dev/null || command -v python3)
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.clegg-installed
OUT    ?= results/paper

.PHONY: test quick paper bench clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[test,dask]'
	touch $(STAMP)

test: $(STAMP)
	$(BIN)/python -m pytest -q -m "slow or not slow"

quick: $(STAMP)
	$(BIN)/python -m pytest -q

paper: $(STAMP)
	$(BIN)/clegg paper --out $(OUT)

bench: $(STAMP)
	$(BIN)/python benchmarks/run.py

clean:
	rm -rf $(VENV) results .pytest_cache
