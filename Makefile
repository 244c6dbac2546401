# gaitsim: `make run` and `make test` are all a user types on a fresh machine; both set up first.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
# Re-install (and so re-compile) when the build definition or any compiled source changes.
BUILD_INPUTS := pyproject.toml tools/setup.sh $(wildcard gaitsim/*.pyx gaitsim/include/*.h gaitsim/src/*.c) \
                $(wildcard generated/*/*.c) $(wildcard generated/*/*.h)
STAMP  := $(VENV)/.installed

.PHONY: setup generate check-generated test fuzz run bench clean

setup: $(STAMP)

# tools/setup.sh prints two lines (what it installs, how long it took) or the failing step; pip's
# own output goes to .venv/setup.log.
$(STAMP): $(BUILD_INPUTS)
	@bash tools/setup.sh $(PYTHON) $(VENV) generate,test,bench
	@touch $(STAMP)

# Regenerate the committed C from modelgen/specs, then rebuild the extensions.
generate: setup
	$(PY) -m modelgen
	$(MAKE) setup

# Regenerate into a temporary folder and byte-compare with generated/ (CI fails on any difference).
check-generated: setup
	$(PY) -m modelgen --check

test: setup check-generated
	$(PY) -m pytest

# The property-based tests of the input boundary (readers, specs, the API), with thousands of examples
# each instead of the suite's few dozen.
fuzz: setup
	HYPOTHESIS_PROFILE=fuzz $(PY) -m pytest -m fuzz -p no:cacheprovider

# The main job on its built-in default: walk ten steps (files and figures in out/walk).
run: setup
	$(VENV)/bin/gaitsim walk --out out/walk

bench: setup
	$(VENV)/bin/gaitsim bench kernels
	$(VENV)/bin/gaitsim bench drop --out out/bench
	$(VENV)/bin/gaitsim bench walk

clean:
	rm -rf build out *.egg-info gaitsim/*.so
