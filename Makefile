# Quick start: `make train` (the main job), `make test` (the suite less its slow end-to-end
# tests) and `make test-slow` (those: kill -9 and SIGTERM resumes, DDP).
# All three create .venv if missing and install the package with its extras.
#
# TORCH is installed first so pip never replaces it: the default pins the CPU build that
# lies on this project's machines. Elsewhere, e.g. on a GPU box: make TORCH=torch test
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV ?= .venv
TORCH ?= torch==2.13.0
PY := $(VENV)/bin/python
# the act2comm program (act2comm --help lists its commands)
ACT2COMM := $(PY) -m act2comm.cli
STAMP := $(VENV)/.installed-stamp

.PHONY: install train capacity test test-slow lint docker-check bench gpu-check reproduce results baselines mutants clean

install: $(STAMP)

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q "$(TORCH)"
	$(PY) -m pip install -q -e ".[dev]"
	touch $(STAMP)

# The main job: the capacity study C(V) of every environment of the paper (written to
# outputs/capacity/*.png and *.json), then Act2Comm on the Lucky Wheel at R = 1/3 (a few
# minutes on 2 cores; its run folder is under outputs/), on 2 threads wherever it runs: the
# numbers depend on the thread count (docs/training.md). The work tree stays as it was:
# `make capacity` rewrites the committed study in results/capacity/.
train: $(STAMP)
	$(ACT2COMM) study --out outputs/capacity
	$(PY) train.py +experiment=wheel trainer.threads=2

capacity: $(STAMP)
	$(ACT2COMM) study --out results/capacity

# Two pytest workers (pytest-xdist), one thread each: the tests are mostly one-threaded
# trainings and apps, so two at a time keep both cores busy without oversubscribing them.
test: $(STAMP)
	OMP_NUM_THREADS=1 $(PY) -m pytest -m "not slow" -n 2 --dist worksteal

test-slow: $(STAMP)
	$(PY) -m pytest -m slow

lint: $(STAMP)
	$(PY) -m ruff check .
	$(PY) -m ruff format --check .
	$(VENV)/bin/hadolint Dockerfile

# Replays the Dockerfile's build steps in a fresh venv and smoke-tests the result (no Docker
# engine runs on our machines). The image's default torch index (download.pytorch.org) is not
# reachable from them; pip's local wheels still supply the pinned CPU build.
DOCKER_TORCH_INDEX ?= https://pypi.org/simple
docker-check: $(STAMP)
	$(PY) .ci/docker_steps.py --build-arg TORCH_INDEX_URL=$(DOCKER_TORCH_INDEX)

bench: $(STAMP)
	$(ACT2COMM) bench capacity
	$(ACT2COMM) bench train
	$(ACT2COMM) bench decode
	$(ACT2COMM) bench train --compare --batch-sizes 256 1024 4096
	$(ACT2COMM) bench decode --compare
	$(ACT2COMM) bench target
	$(ACT2COMM) bench search
	$(ACT2COMM) bench complexity

# On a machine with a CUDA GPU (make TORCH=torch gpu-check): the device tests, which are
# skipped or stand-ins without one, and the training iterations with the networks on the GPU.
gpu-check: $(STAMP)
	$(PY) -m pytest tests/test_devices.py
	$(ACT2COMM) bench train --accelerator gpu --output results/bench/train_gpu.json

# One row of results/README.md (conf/rows.yaml): make reproduce ROW=wheel_r13 [SEED=1]
SEED ?= 0
reproduce: $(STAMP)
	$(ACT2COMM) reproduce $(ROW) --seed $(SEED)

results: $(STAMP)
	$(ACT2COMM) results

# The random code and posterior matching over each setting's reward range, R = 1/2 ... 1/5
# (conf/baselines/*.yaml; no training): results/baselines/, drawn by `make results`.
baselines: $(STAMP)
	for b in wheel ball_p0 ball_p02 robot_p02; do $(PY) evaluate.py -m +baselines=$$b || exit 1; done

# Mutation testing of the core maths (not in CI): each mutant must fail a test. First the
# Python modules of pyproject's [tool.mutmut], then the numba kernels mutated as Python
# (.ci/mutants_kernels.py). Prints both tables and their survivors; docs/testing.md has them.
mutants: $(STAMP)
	$(PY) -m pip install -q -e ".[mutants]"
	rm -rf mutants
	OMP_NUM_THREADS=1 $(VENV)/bin/mutmut run --max-children 2 || true
	$(PY) .ci/mutants_table.py
	$(PY) .ci/mutants_kernels.py

clean:
	rm -rf $(VENV) outputs multirun mutants mutants-kernels .pytest_cache
