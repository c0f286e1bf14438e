# Two entry points, both self-contained on a fresh clone:
#   make demo   set up .venv and run the main job on the embedded simulator
#   make test   set up .venv and run the whole test suite
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
PACKAGES := -e '.[test]' -e ./robots -e ./policies

.PHONY: setup demo test

$(STAMP): pyproject.toml robots/pyproject.toml policies/pyproject.toml scripts/install_system_deps.sh
	scripts/install_system_deps.sh
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install $(PACKAGES)
	touch $(STAMP)

setup: $(STAMP)

demo: setup
	$(BIN)/python scripts/demo.py --output outputs/demo

test: setup
	$(BIN)/python -m pytest
