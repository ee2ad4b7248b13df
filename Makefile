# Two entry points on a fresh machine: `make run` and `make test`.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: run test lint bench clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[all]'
	touch $(STAMP)

## Frontier on the built-in default map: progress bar, summary table, plot in out/.
run: $(STAMP)
	mkdir -p out
	$(BIN)/dronerange simulate --map random:seed=1 --strategy frontier --requests 2000 \
		--plot out/frontier.png --out out/frontier.csv

## Ruff, mypy, then the whole pytest suite (doctests included).
test: $(STAMP)
	$(BIN)/ruff check src tests benchmarks
	$(BIN)/mypy
	$(BIN)/pytest -q

bench: $(STAMP)
	$(BIN)/python benchmarks/bench_requests.py

clean:
	rm -rf $(VENV) out .pytest_cache .mypy_cache .ruff_cache
