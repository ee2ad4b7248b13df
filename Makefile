# Two entry points on a fresh machine: `make run` and `make test`.
# Both install the pinned, hashed requirements.lock into .venv (created if missing) and
# reinstall whenever the lock or pyproject.toml changes. `make lock` refreshes the lock.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
LOCK := requirements.lock
LOCK_PYTHON ?= 3.11

.PHONY: run test lint bench lock clean

$(STAMP): $(LOCK) pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check --require-hashes \
		--no-deps -r $(LOCK)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check --no-deps \
		--no-build-isolation -e .
	touch $(STAMP)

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

bench: $(STAMP)
	$(BIN)/python benchmarks/bench_requests.py

## Re-resolve every dependency (pyproject ranges, all extras, requirements.in, constraints.txt)
## to today's newest versions with hashes; commit the new lock after `make test` passes.
lock: $(STAMP)
	$(BIN)/uv pip compile pyproject.toml requirements.in --all-extras --generate-hashes \
		--python-version $(LOCK_PYTHON) --constraint constraints.txt \
		--custom-compile-command "make lock" --quiet -o $(LOCK)
	$(MAKE) $(STAMP)

clean:
	rm -rf $(VENV) out .pytest_cache .mypy_cache .ruff_cache
