# The workspace's two user commands (README):
#   make demo   runs the main job on the built-in defaults
#   make test   runs every test (package tests with colcon test, then the workspace tests)
# Both create the virtual environment and build the workspace first if needed.

SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
STAMP := $(VENV)/.requirements-installed
OUT ?= out
# Discovery stays on this machine; demo and bench run in a domain of their own (20-99). The
# test suites each claim one of 100-199 that no other suite holds
# (chisel_common.testing.claim_dds_domain).
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST
export ROS_DOMAIN_ID ?= $(shell echo $$(( $$$$ % 80 + 20 )))

# Source the venv and the colcon install space; rclpy's .pth hook sets LD_LIBRARY_PATH.
RUN := source $(VENV)/bin/activate && source install/setup.bash &&

SOURCES := $(shell find src -name '*.py' -o -name 'package.xml' -o -name 'setup.cfg' | sort)

.PHONY: demo test build venv bench bags clean live-client

venv: $(STAMP)

$(STAMP): requirements.txt
	test -x $(VENV)/bin/python || $(PYTHON) -m venv $(VENV)
	$(VENV)/bin/python -m pip install --quiet --disable-pip-version-check -r requirements.txt
	touch $@

build: install/.built

install/.built: $(STAMP) $(SOURCES)
	mkdir -p log
	source $(VENV)/bin/activate && colcon build --event-handlers console_cohesion- summary- \
		status- terminal_title- > log/colcon-build.txt 2>&1 \
		|| (tail -n 40 log/colcon-build.txt; exit 1) || exit 1
	@# ros2 run finds the executables in install/<pkg>/lib/<pkg>/; without the
	@# ros2 CLI they are put on the venv's PATH too (needs install/setup.bash).
	for exe in install/*/lib/chisel_*/*; do ln -sf "$$PWD/$$exe" $(VENV)/bin/; done
	touch $@

demo: build
	$(RUN) chisel demo --out $(OUT)

# test/test_live.py's Foxglove client library (@foxglove/ws-protocol, pinned in
# test/live_client/package-lock.json; node_modules/ is not in git). Without node the
# test is skipped (and says so); with node, npm must install it.
LIVE_CLIENT := test/live_client/node_modules/.package-lock.json

live-client: $(LIVE_CLIENT)

$(LIVE_CLIENT): test/live_client/package.json test/live_client/package-lock.json
	if command -v node >/dev/null; then \
		npm ci --prefix test/live_client --no-audit --no-fund --loglevel=error; \
	else echo 'make test: no node: test/test_live.py will be skipped'; fi

# The workspace tests two at a time (pytest-xdist, a test module per worker): one at a
# time they waited on realtime runs and processes more than they computed (0.83 core
# on average). Tests marked `serial` (they judge timing a test beside them would
# disturb, conftest.py) then run alone. TEST_WORKERS=0 runs every test one at a time.
# docs/results.md, "The test suite".
TEST_WORKERS ?= $(shell [ "$$(nproc)" -ge 2 ] && echo 2 || echo 0)

test: build $(LIVE_CLIENT)
	$(RUN) colcon test --return-code-on-test-failure --event-handlers console_direct- \
		--pytest-args -q -p no:cacheprovider
	$(RUN) colcon test-result --verbose
	$(RUN) python -m pytest -q -p no:cacheprovider -n $(TEST_WORKERS) --dist loadscope \
		-m 'not serial' --durations=15 test; side_by_side=$$?; \
		python -m pytest -q -p no:cacheprovider -m serial --durations=5 test \
		&& exit $$side_by_side

bench: build
	rm -rf $(OUT)/bench
	$(RUN) chisel bench --out $(OUT)/bench

# The sample bags in bags/: the default scenario recorded from the lock-step graph.
bags: build
	rm -rf $(OUT)/bags bags/default_conventional bags/default_two_dof
	$(RUN) chisel graph --mode lockstep --controller both --out $(OUT)/bags
	cp -r $(OUT)/bags/conventional/bag bags/default_conventional
	cp -r $(OUT)/bags/two_dof/bag bags/default_two_dof

clean:
	rm -rf build install log $(OUT)
