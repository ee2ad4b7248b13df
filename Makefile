# Two entry points on a fresh machine: `make run` and `make test`.
# Both install the pinned, hashed requirements.lock into .venv (created if missing) and
# reinstall whenever the lock or pyproject.toml changes. `make lock` refreshes the lock.
# Where cargo is on the PATH they also build the native engine (native/, Rust) from
# native/Cargo.lock with the locked maturin; without cargo dronerange runs on the Python engine.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
NATIVE := $(VENV)/.native
NATIVE_SRC := native/Cargo.toml native/Cargo.lock native/pyproject.toml $(wildcard native/src/*.rs)
# cargo from the PATH, else rustup's default place (a login shell's PATH may be all that has it).
CARGO := $(shell command -v cargo 2>/dev/null || { test -x "$$HOME/.cargo/bin/cargo" && echo "$$HOME/.cargo/bin/cargo"; })
CARGO_PATH := $(abspath $(BIN)):$(dir $(CARGO)):$(PATH)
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

.PHONY: run test test-rl lint fuzz bench lock clean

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

# The optional native engine, a separate package (dronerange-native) that dronerange imports
# when it is installed. Built in release mode from the lock (--locked); ~2.5 min cold.
$(NATIVE): $(STAMP) $(NATIVE_SRC)
ifdef CARGO
	PATH="$(CARGO_PATH)" MATURIN_PEP517_ARGS="--locked" $(BIN)/python -m pip install \
		--quiet --disable-pip-version-check --no-deps --no-build-isolation --force-reinstall \
		./native
	touch $(NATIVE)
else
	@echo "cargo not found: the native engine is not built; dronerange uses the Python engine"
endif

## Frontier on the built-in default map: progress bar, summary table, plot in out/.
run: $(STAMP) $(NATIVE)
	mkdir -p out
	$(BIN)/dronerange simulate --map random:seed=1 --strategy frontier --requests 2000 \
		--plot out/frontier.png --out out/frontier.csv

## Ruff, mypy, the import contracts (pyproject: DESIGN §7 layers), the native crate's tests
## and clippy (with cargo), then the whole pytest suite (doctests, the API fuzz test, browser
## tests).
test: $(STAMP) $(NATIVE)
	$(BIN)/ruff check src tests benchmarks
	$(BIN)/mypy
	$(BIN)/lint-imports --no-cache
ifdef CARGO
	cd native && PATH="$(CARGO_PATH)" cargo test --locked --quiet
	cd native && PATH="$(CARGO_PATH)" cargo clippy --locked --all-targets -- -D warnings
	cd native && PATH="$(CARGO_PATH)" PYO3_PYTHON="$(abspath $(BIN)/python)" cargo clippy \
		--locked --features python -- -D warnings
endif
	$(BIN)/pytest -q

## The RL clients (the rl extra): SB3's check_env, MaskablePPO on a tiny map, behaviour cloning.
test-rl: $(RL_STAMP)
	$(BIN)/python -c "import torch, stable_baselines3, sb3_contrib"  # no silent skips
	$(BIN)/pytest -q -m rl tests/test_gym_rl.py

## cargo fuzz on the native core (nightly Rust and `cargo install cargo-fuzz`; not in `make
## test`): each target for FUZZ_SECONDS, corpus kept in native/fuzz/corpus/.
FUZZ_SECONDS ?= 120
fuzz:
	cd native && for target in trees csr; do \
		PATH="$(CARGO_PATH)" cargo +nightly fuzz run $$target -- \
			-max_total_time=$(FUZZ_SECONDS) || exit 1; done

bench: $(STAMP) $(NATIVE)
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
	rm -rf $(VENV) out .pytest_cache .mypy_cache .ruff_cache native/target
