# Everything the project needs is installed from here into .venv (Python 3.11, pip).
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: install example demo demo-web test lint bench clean

# the compiled schedule kernels are built by the install: a changed source builds it again
$(STAMP): pyproject.toml protean_mav/sim/_rover_kernel.c protean_mav/sim/_copter_kernel.c \
		protean_mav/sim/_kernel_buf.h
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[test]'
	touch $(STAMP)

install: $(STAMP)

## The main job on the bundled example: plan the realistic patrol into out/example.
example: $(STAMP)
	$(BIN)/protean-mav plan missions/campus_patrol.geojson -o out/example --key out/example/patrol.key --json

## The whole loop: SITL up, plan, upload --verify --start, a minute of flight, replay error.
demo: $(STAMP)
	$(BIN)/python -m protean_mav.sitl.demo --out out/demo

## The same flight at real time with the command post in a browser: prints its URL.
demo-web: $(STAMP)
	$(BIN)/python -m protean_mav.sitl.demo --out out/demo-web --speedup 1 --seconds 600 --serve

## The whole test suite (what .ci/run calls). Two workers: with four (2026-12-17) the
## time-keeper flights at 40x and the live-clock and two-SITL checks failed under the load
## the suite itself made (6 of 924); the xdist groups keep each expensive module fixture on
## one worker.
test: $(STAMP)
	MPLBACKEND=Agg $(BIN)/python -m pytest -n 2 --dist loadgroup --durations=30 tests

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/mypy

bench: $(STAMP)
	$(BIN)/python -m bench

clean:
	rm -rf out build *.egg-info .pytest_cache
