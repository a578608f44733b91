# The two commands of the README:
#   make reproduce   runs every study and analysis, writes out/ (results, figures, REPORT.md)
#   make test        runs the test suite
# Each creates or reuses .venv, installs the package with its dependencies, and builds the FMUs.

PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
OUT    ?= out
STAMP  := $(VENV)/.powerassist-installed

.PHONY: reproduce test quick lint venv clean

venv: $(STAMP)

$(STAMP): pyproject.toml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test,cluster]'
	@touch $@

reproduce: $(STAMP)
	$(VENV)/bin/powerassist run all --out $(OUT)

quick: $(STAMP)
	$(VENV)/bin/powerassist run all --quick --out $(OUT)

test: $(STAMP)
	$(PY) -m pytest

lint: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

clean:
	rm -rf $(VENV) $(OUT) build *.egg-info
