# Two entry points, both self-contained on a fresh clone:
#   make demo   set up .venv and run the main job on the embedded simulator
#   make test   set up .venv and run the whole test suite
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
PACKAGES := -e '.[test,viz]' -e './robots[franka]' -e ./robots/env -e ./policies

.PHONY: setup demo test

$(STAMP): pyproject.toml robots/pyproject.toml robots/env/pyproject.toml policies/pyproject.toml scripts/install_system_deps.sh
	scripts/install_system_deps.sh
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install $(PACKAGES)
	touch $(STAMP)

setup: $(STAMP)

# The main job: PPG with the project's SRPNet against the baselines, 3 trials of 10 pushes on simulated
# vines; writes outputs/demo/results.md, exploration.png, trial_strip.png and trial.rrd (ppg-benchmark
# without flags: the full study, with SRPNet's scoring variants too).
demo: setup
	$(BIN)/ppg-benchmark --output_dir=outputs/demo --settings='[vines/base]' --trials=3 \
	  --methods='[srpnet, srpnet_no_image, spaghetti, tiling]' --single_step_plants='[]' --targeted_trials=0

# Every test but franky-sim's, a worker per core (pytest-xdist); then franky-sim's alone, since its arm
# tracks within a millimetre only on a CPU nothing else is using. Both run; either failing fails.
test: setup
	$(BIN)/python -m pytest -m "not franky_sim"; parallel=$$?; \
	$(BIN)/python -m pytest -n0 -m franky_sim; alone=$$?; \
	exit $$(( parallel || alone ))
