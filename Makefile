# seaair: `make demo` and `make test` set everything up from a fresh clone.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed-stamp
FMUS   := build/fmus/Eddy.fmu build/fmus/USV.fmu build/fmus/UAV.fmu
# Test fixtures (fmus/testing), not models: `make SEAAIR_TEST_FMUS=OFF fmus` leaves them out.
SEAAIR_TEST_FMUS ?= ON
TEST_FMUS := $(if $(filter ON,$(SEAAIR_TEST_FMUS)),build/fmus/testing/PartnerUSV.fmu build/fmus/testing/Counter3.fmu)
FMU_SOURCES := $(shell find fmus -type f 2>/dev/null)

.PHONY: all venv fmus test demo bench lint clean

all: fmus

$(STAMP): pyproject.toml constraints.txt
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -c constraints.txt -e '.[dev,dask]'
	touch $@

venv: $(STAMP)

# The FMI headers come from the installed fmpy (its c-code folder).
$(FMUS) $(TEST_FMUS) &: $(STAMP) $(FMU_SOURCES)
	cmake -S fmus -B build/cmake -DCMAKE_BUILD_TYPE=Release -DPython3_EXECUTABLE=$(abspath $(BIN)/python) \
	      -DFMU_OUTPUT_DIR=$(abspath build/fmus) -DSEAAIR_TEST_FMUS=$(SEAAIR_TEST_FMUS) >/dev/null
	cmake --build build/cmake --parallel 2
	@touch $(FMUS) $(TEST_FMUS)

fmus: $(FMUS) $(TEST_FMUS)

test: fmus
	$(BIN)/python -m pytest -q

lint: venv
	$(BIN)/ruff check orchestrator agents reports bench tests

demo: fmus
	$(BIN)/seaair demo

# The benchmarks' extra (Stable-Baselines3 for bench/train.py), pinned like the rest so torch stays the CPU build.
bench: fmus
	$(BIN)/python -m pip install --quiet -c constraints.txt -e '.[bench]'
	@for b in bench/*.py; do echo "== $$b"; $(BIN)/python $$b || exit 1; done

clean:
	rm -rf build out
