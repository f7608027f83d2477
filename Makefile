# Two set-up commands (README): `make demo` and `make test`. Both create .venv when missing.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
OUT ?= out/demo
export NUMBA_THREADING_LAYER ?= omp
export OMP_WAIT_POLICY ?= passive

.PHONY: demo test lint docs bench venv clean

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[test,dask,vector,docs]'
	touch $(STAMP)

venv: $(STAMP)

# the back-analysed SYNTHETIC Peringalam case (data/peringalam/backanalysis.md), rebuilt
# deterministically by the builder when its files are missing
demo: $(STAMP)
	test -f data/peringalam/dem.tif -a -f data/peringalam/case.json || $(PY) scripts/build_synthetic_cases.py --case peringalam
	$(PY) -m maplang models/runout_mc.py --config models/cases/peringalam.toml --samples $(or $(SAMPLES),2000) --workers $(or $(WORKERS),2) --out $(OUT)
	@echo "demo outputs in $(OUT)/: report.html (open it in a browser), summary.md, probability and depth GeoTIFFs with QGIS .qml styles, figures/*.png"

test: $(STAMP)
	$(PY) -m pytest -q

lint: $(STAMP)
	$(PY) -m ruff check maplang models scripts tests
	$(PY) -m ruff format --check maplang models scripts tests

# API reference (Sphinx + numpydoc) in out/docs/html; any warning fails the build
docs: $(STAMP)
	$(PY) -m sphinx -E -W --keep-going -q -b html docs/api out/docs/html

bench: $(STAMP)
	$(PY) scripts/bench_operators.py

clean:
	rm -rf $(VENV) out .pytest_cache
