# og_planner — every target sets itself up (scripts/setup.sh is idempotent and fast when
# nothing changed) and keeps ROS discovery on this machine.
SHELL := /bin/bash
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST
export ROS_DOMAIN_ID ?= 42
PYTEST_ARGS ?=

.PHONY: setup demo demo-all test test-unit bench clean

setup:
	@bash scripts/setup.sh

demo: setup
	@bash scripts/run.sh demo

# The README's results table: every Monte-Carlo interval checked against 4 independent seed blocks.
demo-all: setup
	@bash scripts/run.sh demo --scenario all --seed-blocks 4

# All tiers (unit, ros, graph: see pytest.ini), one worker process per core (pytest-xdist; a
# test file stays in one worker: its module fixtures are built once), and the 15 slowest tests.
PYTEST_WORKERS ?= auto
test: setup
	@bash scripts/run.sh test -n $(PYTEST_WORKERS) --dist loadfile --durations=15 $(PYTEST_ARGS)

# The pure tier only (no ROS, no processes): under a minute.
test-unit: setup
	@bash scripts/run.sh test -m unit --durations=15 $(PYTEST_ARGS)

bench: setup
	@bash scripts/run.sh bench

clean:
	rm -rf ros2_ws/build ros2_ws/install ros2_ws/log
