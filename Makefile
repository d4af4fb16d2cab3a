# dolfrac developer entry points.
#   make demo   create the virtualenv if needed, then run the main demo into results/
#   make test   create the virtualenv if needed, then run the test suite (slow tests excluded)
#   make bench  timing benchmark (results/bench.json)
#   make clean  remove generated results and build/test caches (keeps the virtualenv)
#   make distclean  clean, and remove the virtualenv too
#   make venv DOLFINX=system [PYTHON=...]  a virtualenv on your own DOLFINx (no wheel):
#               --system-site-packages from the Python that imports dolfinx >= 0.10;
#               make test / make demo then use it (the choice is kept in the virtualenv)
#   make test-debian-sid  the default suite against Debian sid's python3-dolfinx in a
#               chroot (root, debootstrap, network to a Debian mirror; SID_ROOT=...)

VENV ?= .venv
DEMO ?= demos/panel_crack_to_cavity.py
DEMO_OUT ?= results/$(basename $(notdir $(DEMO)))
PYTEST_TIMEOUT ?= 900
PYTEST_ARGS ?=
BENCH_ARGS ?=

PY := $(VENV)/bin/python
STAMP := $(VENV)/.dolfrac-installed
# Which DOLFINx the virtualenv uses: wheel (default: the `wheels` extra) or system (the
# DOLFINx of an existing Python, seen through --system-site-packages). An existing
# virtualenv keeps the one it was made with (recorded in $(MODE)).
MODE := $(VENV)/.dolfrac-dolfinx
DOLFINX ?= $(or $(shell cat $(MODE) 2>/dev/null),wheel)
PYTHON ?=

ifeq ($(filter $(DOLFINX),wheel system),)
$(error DOLFINX=$(DOLFINX): use DOLFINX=wheel (the default, the binary wheel) or DOLFINX=system (your own DOLFINx))
endif

.PHONY: venv demo test bench clean distclean test-debian-sid

# An existing virtualenv made for the other DOLFINX is not converted.
define check_mode
	@recorded="$$(cat "$(MODE)" 2>/dev/null || echo wheel)"; \
	if [ -x "$(PY)" ] && [ "$$recorded" != "$(DOLFINX)" ]; then \
	    echo "$(VENV) was made with DOLFINX=$$recorded, not DOLFINX=$(DOLFINX): remove it (make distclean) or pick another VENV=..." >&2; \
	    exit 1; \
	fi
endef

venv: $(STAMP)
	$(check_mode)

ifeq ($(DOLFINX),system)
# Your own DOLFINx: the first candidate of scripts/find-python that imports dolfinx (or
# PYTHON=...); only the `test` extra is installed. When the Python already imports every
# requirement (Debian's or conda's packages) and has setuptools >= 64, pip needs no index:
# `--no-deps --no-build-isolation` (pip would otherwise re-resolve the system packages'
# own metadata against the index); else pip fetches what is missing into the venv.
MISSING_REQS := import importlib.util as u, re, sys, tomllib; \
    p = tomllib.load(open("pyproject.toml", "rb"))["project"]; \
    reqs = p["dependencies"] + p["optional-dependencies"]["test"]; \
    miss = [r for r in reqs if u.find_spec(re.split(r"[^A-Za-z0-9_.-]", r)[0].replace("-", "_")) is None]; \
    miss += [] if int(__import__("setuptools").__version__.split(".")[0]) >= 64 else ["setuptools>=64"]; \
    print(" ".join(miss))
$(STAMP): pyproject.toml
	$(check_mode)
	@set -e; \
	if [ ! -x "$(PY)" ]; then \
	    if [ -n "$(PYTHON)" ]; then py="$(PYTHON)"; \
	    else py="$$(scripts/find-python --import dolfinx)" || { \
	        echo "no Python with DOLFINx found: install it (README: Install with your own DOLFINx) or give PYTHON=/path/to/python" >&2; exit 1; }; \
	    fi; \
	    "$$py" -c 'import sys; sys.exit(sys.version_info < (3, 12))' || { \
	        echo "$$py is Python $$("$$py" -c 'import platform; print(platform.python_version())'); dolfrac needs >= 3.12" >&2; exit 1; }; \
	    "$$py" -c 'import re, sys, dolfinx; v = tuple(map(int, re.findall(r"\d+", dolfinx.__version__)[:2])); sys.exit(v < (0, 10))' || { \
	        echo "$$py: no DOLFINx >= 0.10 ($$("$$py" -c 'import dolfinx; print("found", dolfinx.__version__)' 2>&1 | tail -n 1))" >&2; exit 1; }; \
	    echo "creating $(VENV) with $$py --system-site-packages (DOLFINx $$("$$py" -c 'import dolfinx; print(dolfinx.__version__)'))"; \
	    "$$py" -m venv --system-site-packages "$(VENV)" || { \
	        echo "$$py -m venv failed (Debian/Ubuntu: apt-get install python3-venv)" >&2; exit 1; }; \
	    echo system > "$(MODE)"; \
	fi
	@set -e; missing="$$($(PY) -c '$(MISSING_REQS)' 2>/dev/null || echo '(check failed)')"; \
	if [ -z "$$missing" ]; then \
	    echo "$(PY) -m pip install --no-deps --no-build-isolation -e . (every requirement is there)"; \
	    $(PY) -m pip install --no-deps --no-build-isolation -e .; \
	else \
	    echo "$(PY) -m pip install -e \".[test]\" (missing: $$missing)"; \
	    $(PY) -m pip install -e ".[test]"; \
	fi
	@$(PY) -c 'import dolfinx, petsc4py, mpi4py, dolfrac; print("dolfrac on DOLFINx", dolfinx.__version__, "from", dolfinx.__file__)'
	@touch $@
else
# Re-run the install when pyproject.toml changes; `pip install -e` keeps sources live.
$(STAMP): pyproject.toml
	$(check_mode)
	@set -e; \
	if [ ! -x "$(PY)" ]; then \
	    py="$$(scripts/find-python)"; \
	    echo "creating $(VENV) with $$py"; \
	    "$$py" -m venv "$(VENV)"; \
	fi; \
	if ! "$(PY)" -c 'import sys; sys.exit(sys.version_info < (3, 12))'; then \
	    echo "$(VENV) uses Python $$("$(PY)" -c 'import platform; print(platform.python_version())'); dolfrac needs >= 3.12: remove $(VENV) (make distclean) and retry" >&2; \
	    exit 1; \
	fi
	$(PY) -m pip install --upgrade pip
	$(PY) -m pip install -e ".[wheels,test]"
	@touch $@
endif

demo: venv
	$(PY) $(DEMO) --out $(DEMO_OUT)

# pytest's own exit codes are kept: 5 ("no tests collected") fails the target like any
# other non-zero code, so CI cannot pass without running tests. The default suite runs in
# three pytest processes (test files a-h, i-m, then the rest): one process for all of it was
# ended part-way (twice, at ~365 of 426 tests, with no message), and the a-m process of the
# two-process split died with a segmentation fault at its 368th test (2026-12-22), each
# file passing on its own: native state accumulating in a long process.
TESTS_FIRST := $(sort $(wildcard tests/test_[a-h]*.py))
TESTS_MID := $(sort $(wildcard tests/test_[i-m]*.py))
TESTS_REST := $(filter-out $(TESTS_FIRST) $(TESTS_MID),$(sort $(wildcard tests/test_*.py)))
test: venv
ifeq ($(strip $(PYTEST_ARGS)),)
	$(PY) -m pytest -q --timeout=$(PYTEST_TIMEOUT) $(TESTS_FIRST)
	$(PY) -m pytest -q --timeout=$(PYTEST_TIMEOUT) $(TESTS_MID)
	$(PY) -m pytest -q --timeout=$(PYTEST_TIMEOUT) $(TESTS_REST)
else
	$(PY) -m pytest -q --timeout=$(PYTEST_TIMEOUT) $(PYTEST_ARGS)
endif

bench: venv
	@mkdir -p results
	$(VENV)/bin/dolfrac bench --json results/bench.json $(BENCH_ARGS)

clean:
	rm -rf results build dist *.egg-info .pytest_cache
	find . -path ./$(VENV) -prune -o -type d -name __pycache__ -prune -exec rm -rf {} +

# Debian sid's python3-dolfinx in a chroot (scripts/debian-sid-test; root). Not part of CI.
test-debian-sid:
	PYTEST_TIMEOUT=$(PYTEST_TIMEOUT) scripts/debian-sid-test $(PYTEST_ARGS)

distclean: clean
	rm -rf $(VENV)
