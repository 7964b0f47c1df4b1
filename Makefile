# THOR flight stack. `make demo` and `make test` work on a fresh machine: they create the venv first.
SHELL := /bin/bash
PYTHON ?= python3.11
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
PKGS := src/thor_msgs_py src/thor_dynamics src/thor_control src/thor_transition
# DDS stays on this machine: every process started from here inherits these.
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST
export PYTHONDONTWRITEBYTECODE := 1
export MPLBACKEND := Agg

.PHONY: venv demo test bench blind-benchmark typecheck lock clean

venv: $(STAMP)

$(STAMP): requirements.txt requirements.lock $(foreach p,$(PKGS),$(p)/setup.py)
	@command -v $(PYTHON) >/dev/null || { echo "error: $(PYTHON) not found (Python 3.11 is required)"; exit 1; }
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip==25.3
	$(PY) -m pip install --quiet -r requirements.txt -c requirements.lock
	$(PY) -m pip install --quiet --no-deps --no-build-isolation $(foreach p,$(PKGS),-e $(p))
	touch $(STAMP)

DEMO_VEHICLE ?= mini
# full_flight: hover, FT-a, FT-b, cruise, orbit. `make demo DEMO_SCENARIO=full_flight_back
# DEMO_DURATION=35` flies hover -> FT -> cruise -> the planned back transition -> hover.
DEMO_SCENARIO ?= full_flight
DEMO_DURATION ?= 40
DEMO_OUT := bags/demo_flight

demo: $(STAMP)
	rm -rf $(DEMO_OUT) $(DEMO_OUT).logs $(DEMO_OUT)_report
	$(VENV)/bin/thor-launch flight --vehicle $(DEMO_VEHICLE) --scenario $(DEMO_SCENARIO) --duration $(DEMO_DURATION) \
		--mode lockstep --seed 1 --out $(DEMO_OUT)
	$(VENV)/bin/thor-report $(DEMO_OUT)

test: $(STAMP)
	$(PY) -m pytest -q test

bench: $(STAMP)
	$(VENV)/bin/thor-bench

blind-benchmark: $(STAMP)
	$(VENV)/bin/thor-blind-benchmark

typecheck: $(STAMP)
	$(VENV)/bin/mypy --ignore-missing-imports src/thor_dynamics/thor_dynamics src/thor_msgs_py/thor_msgs_py src/thor_control/thor_control src/thor_transition/thor_transition

lock:
	rm -rf /tmp/thor-lock-venv && $(PYTHON) -m venv /tmp/thor-lock-venv
	/tmp/thor-lock-venv/bin/pip install --quiet -r requirements.txt
	/tmp/thor-lock-venv/bin/pip freeze

clean:
	rm -rf $(VENV) .pytest_cache
