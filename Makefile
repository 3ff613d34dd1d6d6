# keyposer developer commands. Everything runs inside .venv/, which `make setup`
# creates from scratch on a fresh machine (only Python 3.11 and make needed).
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
DEMO_DIR ?= demo-output

.PHONY: setup test test-corpus lint wheel-check pytest demo bench golden clean

setup: $(STAMP)

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test,report,bench]'
	touch $(STAMP)

lint: setup
	$(BIN)/ruff check src tests benchmarks
	$(BIN)/ruff format --check src tests benchmarks
	$(BIN)/mypy

# Build the wheel and install it into a brand-new venv: proves the package
# ships everything it needs outside this checkout.
wheel-check: setup
	rm -rf build/wheel-check && mkdir -p build/wheel-check
	$(BIN)/python -m build --wheel --outdir build/wheel-check/dist . > build/wheel-check/build.log 2>&1 \
		|| (cat build/wheel-check/build.log; exit 1)
	$(PYTHON) -m venv build/wheel-check/venv
	build/wheel-check/venv/bin/python -m pip install --quiet build/wheel-check/dist/*.whl
	cd build && wheel-check/venv/bin/keyposer --version

# The everyday suite: every test but the corpus-wide ones (under 2 minutes with lint and the wheel).
pytest: setup
	$(BIN)/python -m pytest -m "not corpus and not fuzz"

test: lint pytest wheel-check

# The corpus-wide tests (golden key-frames of every method on every shared file, batch
# engines over the corpus, ...) and the fuzzers: slower; CI runs them after make test.
test-corpus: setup
	$(BIN)/python -m pytest -m "corpus or fuzz"

demo: setup
	$(BIN)/keyposer demo -o $(DEMO_DIR)

# Regenerate the golden key-frames: only when a change is meant to move keys (say why in the commit).
golden: setup
	$(BIN)/python tests/golden/make_golden.py

bench: setup
	$(BIN)/python benchmarks/run.py

clean:
	rm -rf $(VENV) build dist $(DEMO_DIR) .pytest_cache
