# seaair: `make demo` and `make test` set everything up from a fresh clone.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed-stamp
# The model FMUs go where the shipped systems refer to them (SSP layout: resources/ beside the .ssd files);
# a wheel installs them at the same place inside the package.
FMU_DIR := scenarios/systems/resources
FMUS   := $(FMU_DIR)/Eddy.fmu $(FMU_DIR)/Eddy128.fmu $(FMU_DIR)/USV.fmu $(FMU_DIR)/UAV.fmu \
          $(FMU_DIR)/libseaair_loop.so
# Test fixtures (fmus/testing), not models: `make SEAAIR_TEST_FMUS=OFF fmus` leaves them out.
SEAAIR_TEST_FMUS ?= ON
TEST_FMUS := $(if $(filter ON,$(SEAAIR_TEST_FMUS)),build/fmus/testing/PartnerUSV.fmu build/fmus/testing/Counter3.fmu build/fmus/testing/AllTypes3.fmu)
# The benchmarks' C floor (fmus/bench/c_floor.c): a build-tree library, not shipped.
BENCH_LIBS := build/cmake/bench/libseaair_c_floor.so
FMU_SOURCES := $(shell find fmus -type f 2>/dev/null)

.PHONY: all venv fmus sysdeps test test-fast demo bench lint wheel clean

all: fmus

# Editable install: the checkout's folders are the seaair.* packages (no CMake run; `make fmus` builds).
$(STAMP): pyproject.toml constraints.txt
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -c constraints.txt -e '.[dev,dask]'
	touch $@

venv: $(STAMP)

# The FMI headers come from the installed fmpy (its c-code folder).
$(FMUS) $(TEST_FMUS) $(BENCH_LIBS) &: $(STAMP) $(FMU_SOURCES)
	cmake -S fmus -B build/cmake -DCMAKE_BUILD_TYPE=Release -DPython3_EXECUTABLE=$(abspath $(BIN)/python) \
	      -DFMU_OUTPUT_DIR=$(abspath $(FMU_DIR)) -DTEST_FMU_OUTPUT_DIR=$(abspath build/fmus/testing) \
	      -DSEAAIR_TEST_FMUS=$(SEAAIR_TEST_FMUS) >/dev/null
	cmake --build build/cmake --parallel 2
	@touch $(FMUS) $(TEST_FMUS) $(BENCH_LIBS)

fmus: $(FMUS) $(TEST_FMUS) $(BENCH_LIBS)

# The tests' system libraries: TBB for ecos (the second SSP engine of tests/test_ssp_export.py), valgrind for
# the FMUs' memory checks. Installed with apt-get when run as root (as CI does), else named.
SYSDEPS_MISSING = $(shell ldconfig -p 2>/dev/null | grep -q 'libtbb\.so\.12' || echo libtbb12) \
                  $(shell command -v valgrind >/dev/null || echo valgrind)
sysdeps:
	@if [ -n "$(strip $(SYSDEPS_MISSING))" ]; then \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
	    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $(SYSDEPS_MISSING) >/dev/null; \
	  else echo "make test needs Debian's $(strip $(SYSDEPS_MISSING)): sudo apt-get install $(SYSDEPS_MISSING)"; exit 1; fi; \
	fi

# One pytest worker a core (pytest-xdist): the tests are independent, each in its own temporary folders.
test: fmus sysdeps
	$(BIN)/python -m pytest -q -n auto

# Everything but the wheel round trip (tests marked slow).
test-fast: fmus
	$(BIN)/python -m pytest -q -n auto -m 'not slow'

lint: venv
	$(BIN)/ruff check seaair orchestrator agents reports bench tests

demo: fmus
	$(BIN)/seaair demo

# A wheel with the FMUs compiled inside: dist/seaair-*.whl (pip install it anywhere, then `seaair demo`).
wheel: venv
	$(BIN)/python -m pip wheel --quiet --no-deps --no-build-isolation -w dist .

# The benchmarks' extra (Stable-Baselines3 for bench/train.py), pinned like the rest so torch stays the CPU build.
bench: fmus
	$(BIN)/python -m pip install --quiet -c constraints.txt -e '.[bench]'
	@for b in bench/*.py; do echo "== $$b"; $(BIN)/python $$b || exit 1; done

clean:
	rm -rf build out dist $(FMU_DIR)
