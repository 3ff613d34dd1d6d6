# keyposer developer commands. Everything runs inside .venv/, which `make setup`
# creates from scratch on a fresh machine (only Python 3.11 and make needed), installing
# exactly the versions pinned (with hashes) in requirements/dev.lock.
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
DEMO_DIR ?= demo-output

# The lock: every package `make setup` installs (the extras below and the build backend),
# pinned with hashes, compiled by uv from pyproject.toml's ranges for every platform.
# uv itself is pinned here and installed by pip into its own venv (build/tools).
LOCK := requirements/dev.lock
comma := ,
EXTRAS := test,report,bench
UV_VERSION := 0.13.8
UV := build/tools/bin/uv
BUILD_REQUIRES := build/lock/build-requires.in
export UV_PYTHON_DOWNLOADS := never
COMPILE = $(UV) pip compile --quiet pyproject.toml $(BUILD_REQUIRES) $(foreach extra,$(subst $(comma), ,$(EXTRAS)),--extra $(extra)) \
	--universal --python-version 3.11 --generate-hashes --no-emit-index-url --no-annotate --custom-compile-command "make lock"

.PHONY: setup lock lock-check test test-corpus test-latest lint wheel-check pytest demo bench golden clean \
	blender-extension blender-venvs lock-blender test-blender

setup: $(STAMP)

$(UV):
	$(PYTHON) -m venv build/tools
	build/tools/bin/python -m pip install --quiet --disable-pip-version-check uv==$(UV_VERSION)

# The build backend's requirement, read from pyproject.toml so that it is stated once.
$(BUILD_REQUIRES): pyproject.toml
	mkdir -p $(dir $@)
	$(PYTHON) -c "import tomllib; print(*tomllib.load(open('pyproject.toml', 'rb'))['build-system']['requires'], sep='\n')" > $@

# Bytecode compiled at install, as pip does for a user: a command then starts without compiling
# its sources (which costs a new interpreter 0.2 s where PYTHONDONTWRITEBYTECODE is set).
$(STAMP): pyproject.toml $(LOCK) | $(UV)
	rm -rf $(VENV)
	$(UV) venv --quiet --python $(PYTHON) $(VENV)
	$(UV) pip sync --quiet --compile-bytecode --python $(BIN)/python $(LOCK)
	$(UV) pip install --quiet --python $(BIN)/python --no-deps --no-build-isolation -e .
	$(BIN)/python -m compileall -q src/keyposer
	touch $(STAMP)

# Refresh the lock: the newest versions pyproject.toml allows (commit the result).
lock: $(BUILD_REQUIRES) | $(UV)
	$(COMPILE) --upgrade -o $(LOCK)

# Fails when the lock no longer matches pyproject.toml: the lock is compiled again with its
# own pins preferred, so only a changed range or a new or dropped package changes a pin.
lock-check: $(BUILD_REQUIRES) | $(UV)
	cp $(LOCK) build/lock/check.lock
	$(COMPILE) -o build/lock/check.lock
	@grep -E '^[a-z0-9]' $(LOCK) > build/lock/pins.old; grep -E '^[a-z0-9]' build/lock/check.lock > build/lock/pins.new
	@diff -u build/lock/pins.old build/lock/pins.new \
		|| (echo "$(LOCK) is stale against pyproject.toml: run 'make lock' and commit it" >&2; exit 1)
	cp $(BLENDER_EXTRA_LOCK) build/lock/blender-check.lock
	$(COMPILE_BLENDER_EXTRA) -o build/lock/blender-check.lock
	@diff -u $(BLENDER_EXTRA_LOCK) build/lock/blender-check.lock \
		|| (echo "$(BLENDER_EXTRA_LOCK) is stale against pyproject.toml: run 'make lock-blender' and commit it" >&2; exit 1)
	@echo "$(LOCK) and $(BLENDER_EXTRA_LOCK) match pyproject.toml"

# The Blender extension (blender/): its zip with keyposer and scipy bundled as wheels, and the
# real Blenders its tests run in: Blender 4.2 LTS, 4.5 LTS and 5.0 as Python modules (bpy from PyPI), each
# in its own venv with the NumPy that Blender bundles (1.26.4), locked in requirements/bpy-*.lock.
BPY_VERSIONS := 4.2 4.5 5.0
EXTENSION := build/blender/keyposer_reduce-$(shell sed -n 's/^__version__ = "\([^"]*\)".*/\1/p' src/keyposer/__init__.py).zip

blender-extension: $(EXTENSION)

$(EXTENSION): $(STAMP) $(wildcard blender/keyposer_reduce/*.py) blender/build_extension.py $(shell find src -name '*.py')
	build/tools/bin/python blender/build_extension.py --uv $(UV)

build/bpy-%/.installed: requirements/bpy-%.lock | $(UV)
	rm -rf build/bpy-$*
	$(UV) venv --quiet --python $(PYTHON) build/bpy-$*
	$(UV) pip sync --quiet --python build/bpy-$*/bin/python requirements/bpy-$*.lock
	touch $@

# keyposer[blender]: the command line reading .fbx, .glb and .gltf through Blender's importers, as a
# user installs it (pip install 'keyposer[blender]': bpy from PyPI, the NumPy it allows), locked in
# requirements/blender-extra.lock (compiled from pyproject.toml: make lock-blender), keyposer editable.
BLENDER_EXTRA := build/keyposer-blender
BLENDER_EXTRA_LOCK := requirements/blender-extra.lock
COMPILE_BLENDER_EXTRA = $(UV) pip compile --quiet pyproject.toml $(BUILD_REQUIRES) --extra blender --python-version 3.11 \
	--python-platform x86_64-manylinux_2_28 -c requirements/blender-extra.in --generate-hashes --no-emit-index-url --no-annotate --custom-compile-command "make lock-blender"

$(BLENDER_EXTRA)/.installed: $(BLENDER_EXTRA_LOCK) pyproject.toml | $(UV)
	rm -rf $(BLENDER_EXTRA)
	$(UV) venv --quiet --python $(PYTHON) $(BLENDER_EXTRA)
	$(UV) pip sync --quiet --python $(BLENDER_EXTRA)/bin/python $(BLENDER_EXTRA_LOCK)
	$(UV) pip install --quiet --python $(BLENDER_EXTRA)/bin/python --no-deps --no-build-isolation -e .
	touch $@

blender-venvs: $(foreach v,$(BPY_VERSIONS),build/bpy-$(v)/.installed) $(BLENDER_EXTRA)/.installed

lock-blender: $(BUILD_REQUIRES) | $(UV)
	$(foreach v,$(BPY_VERSIONS),$(UV) pip compile --quiet requirements/bpy-$(v).in --python-version 3.11 \
		--python-platform x86_64-manylinux_2_28 --generate-hashes --no-emit-index-url --no-annotate \
		--custom-compile-command "make lock-blender" -o requirements/bpy-$(v).lock;)
	$(COMPILE_BLENDER_EXTRA) --upgrade -o $(BLENDER_EXTRA_LOCK)

# The extension in Blender 4.2, 4.5 and 5.0 (installed from its zip, as an animator would): mandatory here
test-blender: setup blender-venvs blender-extension
	KEYPOSER_REQUIRE_BPY=1 $(BIN)/python -m pytest tests/test_blender_extension.py tests/test_blender_files.py

lint: setup
	$(BIN)/ruff check src tests benchmarks blender
	$(BIN)/ruff format --check src tests benchmarks blender
	$(BIN)/mypy

# Build the wheel and install it into a brand-new venv: proves the package
# ships everything it needs outside this checkout.
wheel-check: setup
	rm -rf build/wheel-check && mkdir -p build/wheel-check
	$(BIN)/python -m build --wheel --no-isolation --outdir build/wheel-check/dist . > build/wheel-check/build.log 2>&1 \
		|| (cat build/wheel-check/build.log; exit 1)
	$(PYTHON) -m venv build/wheel-check/venv
	build/wheel-check/venv/bin/python -m pip install --quiet build/wheel-check/dist/*.whl
	cd build && wheel-check/venv/bin/keyposer --version

# The everyday suite: every test but the corpus-wide ones (under 2 minutes with lint and the wheel).
pytest: setup
	$(BIN)/python -m pytest -m "not corpus and not fuzz"

test: lock-check lint pytest wheel-check

# The everyday tests on the newest versions pyproject.toml allows (not the lock), in their
# own venv: a release that breaks keyposer is seen here before users meet it. CI runs it
# and reports it, but does not fail on it (a green run must not depend on the day). The tests
# marked bpy run in Blender's own venvs, on locked versions either way: not run again here.
test-latest: | $(UV)
	rm -rf build/latest
	$(UV) venv --quiet --python $(PYTHON) build/latest
	$(UV) pip install --quiet --python build/latest/bin/python --upgrade -e '.[$(EXTRAS)]'
	@$(UV) pip freeze --python build/latest/bin/python | grep -v '^-e' > build/latest/pins.txt
	@echo "newest allowed versions that differ from $(LOCK):"; \
		grep -E '^[a-z0-9]' $(LOCK) | sed 's/ .*//' | sort > build/latest/locked.txt; \
		tr A-Z_ a-z- < build/latest/pins.txt | sort | comm -13 build/latest/locked.txt - | sed 's/^/  /'
	build/latest/bin/python -m pytest -m "not corpus and not fuzz and not bpy" -p no:cacheprovider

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
