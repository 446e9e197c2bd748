# ACLD testbed: two commands do everything (make demo, make test); make setup is idempotent.
SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
VPY := $(VENV)/bin/python
REQ_STAMP := $(VENV)/.requirements-installed
WS := ros_ws
PYTEST_ARGS ?=
ENV := source ./activate &&

.PHONY: setup build demo test bench lint format clean

setup: $(REQ_STAMP) build

$(VPY):
	$(PYTHON) -m venv $(VENV)

# Reinstalled only when requirements.txt changes.
$(REQ_STAMP): requirements.txt | $(VPY)
	$(VPY) -m pip install --quiet --upgrade pip
	$(VPY) -m pip install --quiet -r requirements.txt
	touch $@

build: $(REQ_STAMP)
	cd $(WS) && ../$(VENV)/bin/colcon build --event-handlers console_stderr- console_cohesion-
	@# The fallback ros2 command lives in .venv only; it finds acld_ros2cli through the workspace.
	@printf '%s\n' '#!/usr/bin/env bash' \
		'# Fallback ros2 command of the ACLD testbed (written by make setup).' \
		'here="$$(cd "$$(dirname "$${BASH_SOURCE[0]}")" && pwd)"' \
		'IFS=: read -ra _paths <<< "$${PYTHONPATH:-}"' \
		'for _path in "$${_paths[@]}"; do [ -d "$$_path/acld_ros2cli" ] && exec "$$here/python" -m acld_ros2cli.cli "$$@"; done' \
		'echo "ros2: the testbed workspace is not sourced in this shell: run '"'"'source ./activate'"'"' in the checkout (.venv/bin/activate alone does not source it)" >&2' \
		'exit 1' > $(VENV)/bin/ros2
	@chmod +x $(VENV)/bin/ros2

demo: setup
	$(ENV) ros2 run acld_bringup experiment

# The whole suite runs as two sessions at once (tests/run_suite.sh: the process tests, and the
# in-process tests beside them under nice); a selection (PYTEST_ARGS) runs as one session.
test: setup
ifeq ($(strip $(PYTEST_ARGS)),)
	$(ENV) tests/run_suite.sh tests ros_ws/src/acld_law_example/test
else
	$(ENV) python -m pytest $(PYTEST_ARGS) tests ros_ws/src/acld_law_example/test
endif

# The benchmark peers (bench/requirements.txt) are installed here only, not by make setup.
BENCH_STAMP := $(VENV)/.bench-requirements-installed
$(BENCH_STAMP): bench/requirements.txt $(REQ_STAMP)
	$(VPY) -m pip install --quiet -r bench/requirements.txt
	touch $@

bench: setup $(BENCH_STAMP)
	$(ENV) python bench/run.py

lint: $(REQ_STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .
	@# Static type check of the rclpy-free foundation (configured in pyproject.toml).
	$(VENV)/bin/mypy

format: $(REQ_STAMP)
	$(VENV)/bin/ruff check --fix .
	$(VENV)/bin/ruff format .

clean:
	rm -rf $(WS)/build $(WS)/install $(WS)/log
