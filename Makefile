# og_planner — every target sets itself up (scripts/setup.sh is idempotent and fast when
# nothing changed) and keeps ROS discovery on this machine.
SHELL := /bin/bash
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST
export ROS_DOMAIN_ID ?= 42
PYTEST_ARGS ?=

.PHONY: setup demo demo-all test bench clean

setup:
	@bash scripts/setup.sh

demo: setup
	@bash scripts/run.sh demo

demo-all: setup
	@bash scripts/run.sh demo --scenario all

test: setup
	@bash scripts/run.sh test $(PYTEST_ARGS)

bench: setup
	@bash scripts/run.sh bench

clean:
	rm -rf ros2_ws/build ros2_ws/install ros2_ws/log
