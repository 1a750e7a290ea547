# omnitrack — the two set-up commands on a fresh machine are `make demo` and `make test`.
# Both create ./.venv and install omnitrack into it when needed (or use the active virtualenv, as CI does).

VENV ?= .venv
ifdef VIRTUAL_ENV
PY := $(VIRTUAL_ENV)/bin/python
else
PY := $(VENV)/bin/python
endif
PYTHON3 ?= python3
DEMO_DIR ?= demo-work
export NUMBA_CACHE_DIR ?= $(CURDIR)/.numba-cache

.PHONY: setup demo test bench config model clean help

help:
	@echo "make demo    synthetic omni scenes -> the whole pipeline -> metrics table, overlays, plots ($(DEMO_DIR)/)"
	@echo "make test    the test suite"
	@echo "make bench   benchmark scripts -> bench-results/BENCH.md"
	@echo "make config  regenerate configs/default.yaml from omnitrack/config/*.py"
	@echo "make model   retrain the default detector model shipped in omnitrack/data/"

setup:
	@if [ -z "$$VIRTUAL_ENV" ] && [ ! -x "$(VENV)/bin/python" ]; then \
		echo "creating virtualenv $(VENV)"; $(PYTHON3) -m venv $(VENV) && $(VENV)/bin/python -m pip install -q --upgrade pip; fi
	@$(PY) -c "import omnitrack, pytest, hypothesis, numba, cv2, sklearn, filterpy, matplotlib" 2>/dev/null || \
		$(PY) -m pip install -e '.[dev]'

demo: setup
	$(PY) scripts/demo.py --out $(DEMO_DIR)

test: setup
	$(PY) -m pytest -q

bench: setup
	$(PY) scripts/bench_all.py --out bench-results

config: setup
	$(PY) -m omnitrack.config > configs/default.yaml

model: setup
	$(PY) scripts/make_model.py

clean:
	rm -rf $(DEMO_DIR) bench-results .pytest_cache .numba-cache
