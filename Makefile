# demlbm: one-command set-up.  `make demo` and `make test` install whatever is
# missing (LIGGGHTS from Debian, a .venv with the package) and then do their job.
SHELL := /bin/bash
VENV  := .venv
PY    := $(VENV)/bin/python
STAMP := $(VENV)/.installed
LIGGGHTS_LIB := /usr/lib/x86_64-linux-gnu/libliggghts.so.3

.PHONY: all setup liggghts venv demo test test-fast lint bench clean

all: test

setup: liggghts venv

# LIGGGHTS 3.8 from Debian (library + executable) and the GNU OpenMP runtime that
# numba's OpenMP threading layer needs (coupler/threading_layer.py); skipped when there.
liggghts:
	@if ldconfig -p | grep -q 'libliggghts.so.3' && ldconfig -p | grep -q 'libgomp.so.1'; then \
	    echo "[setup] LIGGGHTS and OpenMP runtime present"; \
	else \
	    echo "[setup] installing LIGGGHTS and libgomp1 from Debian packages"; \
	    export DEBIAN_FRONTEND=noninteractive; \
	    apt-get update -q && apt-get install -y -q libliggghts3 liggghts libgomp1; \
	fi

# Virtual environment with the package (editable) and its dev extra; re-done
# only when pyproject.toml changes.
venv: $(STAMP)

$(STAMP): pyproject.toml
	@python3 -c "import ensurepip, venv" 2>/dev/null || { \
	    echo "[setup] installing python3-venv from Debian packages"; \
	    export DEBIAN_FRONTEND=noninteractive; \
	    apt-get update -q && apt-get install -y -q python3-venv python3-dev; }
	@test -x $(PY) || python3 -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[dev]'
	@touch $(STAMP)

demo: setup
	$(VENV)/bin/demlbm demo

test: setup
	$(PY) -m pytest -q

lint: venv
	$(VENV)/bin/ruff check lbm coupler tests benchmarks

bench: setup
	$(PY) -m pip install -q -e '.[bench]'
	$(VENV)/bin/demlbm bench lbm --json

clean:
	rm -rf $(VENV) build *.egg-info "$${XDG_CACHE_HOME:-$$HOME/.cache}/demlbm"
