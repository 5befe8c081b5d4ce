# geocage pipeline. `make demo` and `make test` create their own environment.
SHELL := /bin/bash
export OPENBLAS_NUM_THREADS ?= 1
.DELETE_ON_ERROR:
.SUFFIXES:

PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed-stamp
GEOCAGE := $(BIN)/geocage
OUT    := out
SHARED := ../shared/data

REGIONS := kattegat firth_of_lorn medes sandy_strait
CONFIGS := sample $(REGIONS)

.PHONY: help venv demo test lint all survey sweep bench clean $(CONFIGS)

help:
	@echo "make demo    - plan and simulate on the embedded Salish Sea sample (out/sample/)"
	@echo "make test    - lint and run the whole test suite"
	@echo "make all     - plan every pipelines/*.toml scenario into out/<name>/"
	@echo "make survey BATHY=x.tif COAST=land.shp CONFIG=pipelines/x.toml [NAME=x]"
	@echo "make sweep CONFIG=pipelines/sweep_kattegat.toml [SPACING=2000] - AUVs needed for a sighting anywhere"
	@echo "make bench   - run the benchmarks in bench/"

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[test]'
	touch $@

venv: $(STAMP)

# The embedded sample survey, built from data that installed packages ship.
$(OUT)/sample-data/salish_sea.tif: $(STAMP)
	$(GEOCAGE) sample --out $(OUT)/sample-data --overwrite

$(OUT)/sample/plan.geojson: pipelines/sample.toml $(OUT)/sample-data/salish_sea.tif $(STAMP)
	$(GEOCAGE) plan $< --out $(@D) --overwrite

$(OUT)/sample-sim/timeline.json: pipelines/sample.toml $(OUT)/sample-data/salish_sea.tif $(STAMP)
	$(GEOCAGE) simulate $< --out $(@D) --seed 1 --overwrite

demo: $(OUT)/sample/plan.geojson $(OUT)/sample-sim/timeline.json
	$(GEOCAGE) -q verify $(OUT)/sample
	@echo
	@echo "Open $(OUT)/sample/report.html in a browser: the decision, the map, the tables and figures."
	@echo "Missions: $(OUT)/sample/ (QGroundControl .plan files, routes.gpx); GIS: plan.geojson, plan.kml"
	@echo "Figures: $(OUT)/sample/summary.json (fields and units: docs/summary.schema.json)"
	@echo "Simulation: $(OUT)/sample-sim/timeline.json and $(OUT)/sample-sim/phase-K/report.html"

lint: $(STAMP)
	$(BIN)/ruff check geocage tests bench
	$(BIN)/ruff format --check geocage tests bench
	$(BIN)/lint-imports --no-cache

# One worker per core (pytest-xdist); a test file stays on one worker so its module fixtures run once.
test: lint
	$(BIN)/python -m pytest -q -n auto --dist loadfile

# One target per region config; each plan depends on its config and its inputs.
$(OUT)/kattegat/plan.geojson: pipelines/kattegat.toml $(SHARED)/kattegat_danish_straits/bathymetry.tif $(SHARED)/kattegat_danish_straits/land.shp $(STAMP)
	$(GEOCAGE) plan $< --out $(@D) --overwrite
$(OUT)/firth_of_lorn/plan.geojson: pipelines/firth_of_lorn.toml $(SHARED)/firth_of_lorn_scotland/bathymetry.tif $(SHARED)/firth_of_lorn_scotland/land.shp $(STAMP)
	$(GEOCAGE) plan $< --out $(@D) --overwrite
$(OUT)/medes/plan.geojson: pipelines/medes.toml $(SHARED)/medes_islands_catalonia/bathymetry.tif $(SHARED)/medes_islands_catalonia/land_from_raster_mask.shp $(STAMP)
	$(GEOCAGE) plan $< --out $(@D) --overwrite
$(OUT)/sandy_strait/plan.geojson: pipelines/sandy_strait.toml $(SHARED)/sandy_strait_queensland/bathymetry.tif $(SHARED)/sandy_strait_queensland/land.shp $(STAMP)
	$(GEOCAGE) plan $< --out $(@D) --overwrite

$(CONFIGS): %: $(OUT)/%/plan.geojson

all: $(addprefix $(OUT)/,$(addsuffix /plan.geojson,$(CONFIGS)))

# Any survey: make survey BATHY=path.tif COAST=land.shp CONFIG=pipelines/x.toml
NAME ?= survey
survey: $(STAMP)
	@test -n "$(BATHY)" -a -n "$(CONFIG)" || { echo "usage: make survey BATHY=x.tif [COAST=land.shp] CONFIG=x.toml [NAME=x]"; exit 2; }
	$(GEOCAGE) plan $(CONFIG) --out $(OUT)/$(NAME) --overwrite \
	  --set terrain.bathymetry='"$(abspath $(BATHY))"' \
	  $(if $(COAST),--set terrain.coastline='"$(abspath $(COAST))"')

# The AUVs needed for a sighting anywhere in a survey (Dask); re-running continues an interrupted sweep.
SPACING ?= 2000
sweep: $(STAMP)
	@test -n "$(CONFIG)" || { echo "usage: make sweep CONFIG=pipelines/x.toml [SPACING=2000]"; exit 2; }
	$(GEOCAGE) sweep $(CONFIG) --out $(OUT)/$(basename $(notdir $(CONFIG)))-$(SPACING)m --spacing-m $(SPACING)

bench: $(STAMP)
	$(BIN)/pip install --quiet -e '.[bench]'
	for b in bench/bench_*.py; do echo "== $$b"; $(BIN)/python $$b || exit 1; done

clean:
	rm -rf $(OUT)
