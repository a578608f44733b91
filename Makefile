# The two commands of the README:
#   make reproduce   runs every study and analysis, writes out/ (results, figures, REPORT.md)
#   make test        runs the test suite
# Each creates or reuses .venv, installs the package with its dependencies, and builds the
# project's FMUs from their C sources into build/fmus (cmake and gcc), and compiles the
# numba kernels of the closed-loop sweeps into their cache.

# Python: python3.12 where one runs (drake 1.58), else python3 (3.11: drake 1.51.1). pyenv's
# shim for a version that is installed but not selected fails, so its versions are tried too.
PYTHON ?= $(shell for p in python3.12 $$(ls -d $$HOME/.pyenv/versions/3.12*/bin/python3.12 2>/dev/null); do \
            $$p -c 'import sys; assert sys.version_info >= (3, 12)' >/dev/null 2>&1 && { echo $$p; exit 0; }; \
          done; echo python3)
VENV   ?= .venv

# Where the environment sets PYTHONDONTWRITEBYTECODE (this machine image does), every Python
# process compiles the project's sources again and pytest rewrites every test module again: a
# test worker's collection took 9.5 s, 4.4 s with the caches. The project's commands keep
# bytecode (__pycache__/, ignored by git; a read-only tree only skips the caching).
unexport PYTHONDONTWRITEBYTECODE
PY     := $(VENV)/bin/python
OUT    ?= out
STAMP  := $(VENV)/.powerassist-installed

.PHONY: reproduce test test-portable test-install quick lint venv clean system-deps docs bench

venv: $(STAMP)

# Debian packages the pictures and the headless checks need: Graphviz's `dot` (diagram
# pictures) and Chromium (the HTML report and the Meshcat replay opened headless). Installed
# with apt-get when missing and running as root (CI); otherwise a note says what to install.
SYSTEM_DEPS := dot:graphviz chromium:chromium

system-deps:
	@for dep in $(SYSTEM_DEPS); do \
	  cmd=$${dep%%:*}; pkg=$${dep##*:}; \
	  command -v $$cmd >/dev/null 2>&1 && continue; \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then \
	    echo "installing $$pkg (apt-get)"; \
	    export DEBIAN_FRONTEND=noninteractive; \
	    apt-get install -y --no-install-recommends $$pkg >/dev/null 2>&1 \
	      || (apt-get update >/dev/null && apt-get install -y --no-install-recommends $$pkg >/dev/null) \
	      || echo "note: apt-get could not install $$pkg"; \
	  else \
	    echo "note: $$cmd not found: install the Debian/Ubuntu package $$pkg (apt-get install $$pkg)"; \
	  fi; \
	done

$(STAMP): pyproject.toml | system-deps
	@test -x $(PY) || { echo "creating $(VENV) with $(PYTHON) ($$($(PYTHON) --version 2>&1))"; $(PYTHON) -m venv $(VENV); }
	@echo "using $$($(PY) --version 2>&1) in $(VENV) (drake 1.58 on 3.12, 1.51.1 on 3.11)"
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test,cluster,export,docs]'
	$(PY) -m powerassist.fmus.build > $(VENV)/fmu-build.log 2>&1 || (cat $(VENV)/fmu-build.log; exit 1)
	$(PY) -m powerassist.diagrams.arm_batch  # compile the sweep kernels into numba's cache
	$(PY) -m powerassist.diagrams.door_ensemble  # and the door ensemble's (issue #11)
	@touch $@

reproduce: $(STAMP)
	$(VENV)/bin/powerassist run all --out $(OUT)

quick: $(STAMP)
	$(VENV)/bin/powerassist run all --quick --out $(OUT)

test: $(STAMP)
	$(VENV)/bin/ruff check .
	$(PY) -m pytest -n 2 --dist loadgroup --no-loadscope-reorder

# The numerical tests again under another CPU code path (numpy's baseline SIMD kernels, an older
# OpenBLAS core, numba for a generic CPU in its own cache): tests/portable_env.py says which.
PORTABLE_TESTS ?= tests/core/test_portable_env.py tests/analysis/test_linearization.py \
  tests/analysis/test_stability.py tests/analysis/test_design.py tests/systems/redundancy \
  tests/systems/door tests/systems/fspac tests/systems/arm/test_arm_kinematics.py \
  tests/diagrams/test_door_ensemble.py
test-portable: $(STAMP)
	@$(PY) tests/portable_env.py build/numba-generic
	eval "$$($(PY) tests/portable_env.py build/numba-generic)" && \
	  $(PY) -m pytest -n 2 --dist loadgroup -m "not slow" $(PORTABLE_TESTS)

# The documentation site (Sphinx + MyST, the tutorial notebooks executed with the venv's kernel),
# warnings as errors, offline; HTML in build/docs/html (open build/docs/html/index.html).
docs: $(STAMP)
	$(PY) -m sphinx -W --keep-going -q -b html docs build/docs/html
	POWERASSIST_DOCS_HTML=build/docs/html $(PY) -m pytest -p no:cacheprovider -n 0 -q docs/test_rendered.py
	$(PY) -m pytest -p no:cacheprovider -n 0 -q tests/docs/test_notebooks.py

# A non-editable install (a wheel of this checkout, --no-deps, in a fresh venv) used from another
# folder: tests/install (slow, a few minutes; CI runs it, make test does not)
test-install: $(STAMP)
	$(PY) -m pytest -p no:cacheprovider -n 0 tests/install

# every benchmark, one table (CPU times, ratios to the baseline revision measured in the same
# run, machine, date, load), also written to docs/benchmarks.md; BENCH_ARGS=--all adds the
# benchmarks with their own reports, --full the full vdtg_design study
bench: $(STAMP)
	$(PY) benchmarks/run_all.py $(BENCH_ARGS)

lint: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

clean:
	rm -rf $(VENV) $(OUT) build *.egg-info
