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
	$(BIN)/pip install -q -e ".[test,deploy,figures,ray]"
	touch $(STAMP)

install: $(STAMP)

# `make train` runs a preset of conf/experiment/ that ends by itself: on a CUDA machine blind_stairs_gpu
# (stairs, 220 M frames: about 20 minutes on one H100), else blind_flat_cpu (flat ground, within 35
# minutes on 2 cores). The last lines say where the policy is and how to evaluate it. EXPERIMENT=NAME
# runs another preset (blind_released: the authors' 1.5 B-frame schedule); ARGS adds Hydra overrides.
EXPERIMENT ?=
CUDA_PRESET := import torch; print('blind_stairs_gpu' if torch.cuda.is_available() else 'blind_flat_cpu')

train: $(STAMP)
	@exp="$(EXPERIMENT)"; [ -n "$$exp" ] || exp=$$($(BIN)/python -c "$(CUDA_PRESET)") || exit 1; \
	echo "$(BIN)/python recipes/train.py +experiment=$$exp $(ARGS)"; \
	$(BIN)/python recipes/train.py +experiment=$$exp $(ARGS)

# Lint and format check first (ruff's rules and line length are in pyproject.toml), then the tests.
test: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/python -m pytest -q tests $(ARGS)

bench: $(STAMP)
	$(BIN)/python benchmarks/sim_throughput.py $(ARGS)

clean:
	rm -rf $(VENV) runs outputs .pytest_cache
