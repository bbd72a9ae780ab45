# The two set-up commands of the README:
#   make demo   - the main job: fly the default mission and write its picture (out/)
#   make test   - the whole test suite
# Both create .venv and install the project (with its test extra) on first use.

VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed-stamp

.PHONY: demo test lint bench clean

# Python >= 3.11's own pip installs the editable project (PEP 660): no pip upgrade (a download).
# --no-compile: Python compiles a module the first time it is imported, so the hundreds of
# modules never imported (scipy's, matplotlib's) cost nothing (half the install's CPU time).
$(STAMP): pyproject.toml
	python3 -m venv $(VENV)
	$(VENV)/bin/pip install --quiet --no-compile -e '.[test]'
	touch $(STAMP)

# The daemon flies the default mission against the built-in vehicle (two processes over
# loopback); the picture is drawn from the vehicle's ground truth (tools/demo.py).
demo: $(STAMP)
	$(PY) -m tools.demo --mission config/missions/paper-2d-two.yaml --out out

test: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/pytest -n 2 --dist loadgroup -q

bench: $(STAMP)
	$(PY) -m bench

clean:
	rm -rf out .pytest_cache .ruff_cache
