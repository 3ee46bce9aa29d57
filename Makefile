# modsynth: `make run` sets up (runtime dependencies only) and serves; `make test` sets up
# (with the test extras) and runs the tests.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
RUNTIME_STAMP := $(VENV)/.installed-runtime
TEST_STAMP := $(VENV)/.installed-test
HOST ?= 127.0.0.1
PORT ?= 8000
WORKERS ?= 2

# the same floating-point paths on every x86-64 machine with AVX2 (the golden snapshots,
# tests/golden.py, hold on one platform): OpenBLAS's Haswell kernels and numpy's SIMD level
# X86_V3, not the AVX-512 ones of a larger CPU
TEST_ENV := $(shell grep -qw avx2 /proc/cpuinfo 2>/dev/null && [ "$$(uname -m)" = x86_64 ] && \
	echo 'OPENBLAS_CORETYPE=Haswell NPY_DISABLE_CPU_FEATURES="X86_V4 AVX512_ICL AVX512_SPR"')

.PHONY: setup setup-runtime test run bench openapi clean viewer-assets golden

setup: $(TEST_STAMP)

setup-runtime: $(RUNTIME_STAMP)

$(BIN)/python:
	$(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip

# the runtime dependencies of pyproject.toml, no test extras
$(RUNTIME_STAMP): pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install -q -e .
	touch $(RUNTIME_STAMP)

# the test extras too, and Debian's check_urdf for the URDF tests
$(TEST_STAMP): pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install -q -e ".[test]"
	@command -v check_urdf >/dev/null 2>&1 || (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq liburdfdom-tools) || echo "warning: could not install liburdfdom-tools (check_urdf)"
	@command -v chromium >/dev/null 2>&1 || (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium) || echo "warning: could not install chromium (the viewer tests need it)"
	touch $(TEST_STAMP) $(RUNTIME_STAMP)

# two pytest-xdist workers (the suite is safe under it: free ports, a tmp dir and a PostgreSQL schema per
# test); --dist loadgroup keeps each file (or the files that share a run, tests/conftest.py) on one worker,
# --no-loadscope-reorder keeps conftest.py's order (slowest files first, so both workers end together)
test: setup
	$(TEST_ENV) $(BIN)/python -m pytest -q -n 2 --dist loadgroup --no-loadscope-reorder

# rewrite the golden snapshots (tests/golden.py) on this platform; only when outputs change on purpose
golden: setup
	$(TEST_ENV) $(BIN)/python -m tests.golden --update

run: setup-runtime
	MODSYNTH_DATA_DIR=$${MODSYNTH_DATA_DIR:-./data} $(BIN)/modsynth serve --host $(HOST) --port $(PORT) --workers $(WORKERS)

bench: setup
	$(BIN)/python bench/synthesis.py
	$(BIN)/python bench/known_arm.py
	$(BIN)/python bench/ik.py
	$(BIN)/python bench/planning.py
	$(BIN)/python bench/timing.py
	$(BIN)/python bench/api.py
	$(BIN)/python bench/whole_job.py
	$(BIN)/python bench/time_limit.py
	$(BIN)/python bench/base_region.py
	$(BIN)/python bench/paths.py --seeds 10

openapi: setup
	$(BIN)/modsynth openapi --out openapi/openapi.json

# rebuild engine/export/viewer_assets/vendor.js from npm (three, urdf-loader; see its README); not needed to run
viewer-assets:
	cd engine/export/viewer_assets/src && npm install --no-save --no-package-lock && npm run build

clean:
	rm -rf $(VENV) data .pytest_cache
