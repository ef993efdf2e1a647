# Two commands do all the set-up on a fresh machine: `make train` and `make test`.
PY ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: train test install bench clean

$(BIN)/python:
	$(PY) -m venv $(VENV)

# torch is pinned to 2.13.0: on these machines that is the CPU build on disk (a bare `torch`
# would pull a multi-GB CUDA build).
$(STAMP): pyproject.toml | $(BIN)/python
	$(BIN)/pip install -q -U pip
	$(BIN)/pip install -q -e ".[test,deploy,figures]"
	touch $(STAMP)

install: $(STAMP)

train: $(STAMP)
	$(BIN)/python recipes/train.py +stage=blind $(ARGS)

test: $(STAMP)
	$(BIN)/python -m pytest -q tests $(ARGS)

bench: $(STAMP)
	$(BIN)/python benchmarks/sim_throughput.py $(ARGS)

clean:
	rm -rf $(VENV) runs outputs .pytest_cache
