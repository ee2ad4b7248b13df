# Two entry points on a fresh machine: `make run` and `make test`.
# Both install the pinned, hashed requirements.lock into .venv (created if missing) and
# reinstall whenever the lock or pyproject.toml changes. `make lock` refreshes the lock.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
LOCK := requirements.lock
LOCK_PYTHON ?= 3.11
# The rl extra (Stable-Baselines3, sb3-contrib, torch: gigabytes) has a lock of its own, installed
# into the same venv by `make test-rl` only. Every other extra is in requirements.lock.
RL_LOCK := requirements-rl.lock
RL_STAMP := $(VENV)/.installed-rl
LOCK_EXTRAS = $(shell $(PYTHON) -c 'import tomllib; extras = tomllib.load(open("pyproject.toml", \
	"rb"))["project"]["optional-dependencies"]; print(*(f"--extra {e}" for e in extras if e != "rl"))')
# Torch's Linux wheel on PyPI links against NVIDIA's CUDA libraries, so they are installed (torch
# does not load without them), but these GPU-only packages, which torch imports only on a GPU or
# for torch.compile, are left out of the rl lock: about 530 MB of the 3.2 GB download.
RL_GPU_ONLY := triton nvidia-cusolver nvidia-cuda-cccl nvidia-nvtx cuda-toolkit cuda-bindings \
	cuda-pathfinder

.PHONY: run test test-rl lint bench lock clean

$(STAMP): $(LOCK) pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check --require-hashes \
		--no-deps -r $(LOCK)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check --no-deps \
		--no-build-isolation -e .
	touch $(STAMP)

$(RL_STAMP): $(STAMP) $(RL_LOCK)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check --require-hashes \
		--no-deps -r $(RL_LOCK)
	touch $(RL_STAMP)

## Frontier on the built-in default map: progress bar, summary table, plot in out/.
run: $(STAMP)
	mkdir -p out
	$(BIN)/dronerange simulate --map random:seed=1 --strategy frontier --requests 2000 \
		--plot out/frontier.png --out out/frontier.csv

## Ruff, mypy, the import contracts (pyproject: DESIGN §7 layers), then the whole pytest suite (doctests, the API fuzz test, browser tests).
test: $(STAMP)
	$(BIN)/ruff check src tests benchmarks
	$(BIN)/mypy
	$(BIN)/lint-imports --no-cache
	$(BIN)/pytest -q

## The RL clients (the rl extra): SB3's check_env, MaskablePPO on a tiny map, behaviour cloning.
test-rl: $(RL_STAMP)
	$(BIN)/python -c "import torch, stable_baselines3, sb3_contrib"  # no silent skips
	$(BIN)/pytest -q -m rl tests/test_gym_rl.py

bench: $(STAMP)
	$(BIN)/python benchmarks/bench_requests.py

## Re-resolve every dependency (pyproject ranges, all extras, requirements.in, constraints.txt)
## with hashes, keeping the pins already there; the rl extra within requirements.lock's pins.
## Commit the new locks after `make test` and `make test-rl` pass.
lock: $(STAMP)
	$(BIN)/uv pip compile pyproject.toml requirements.in $(LOCK_EXTRAS) --generate-hashes \
		--python-version $(LOCK_PYTHON) --constraint constraints.txt \
		--custom-compile-command "make lock" --quiet -o $(LOCK)
	$(BIN)/uv pip compile pyproject.toml --extra rl --generate-hashes \
		--python-version $(LOCK_PYTHON) --constraint constraints.txt --constraint $(LOCK) \
		$(addprefix --no-emit-package ,$(RL_GPU_ONLY)) \
		--custom-compile-command "make lock" --quiet -o $(RL_LOCK)
	$(MAKE) $(STAMP)

clean:
	rm -rf $(VENV) out .pytest_cache .mypy_cache .ruff_cache
