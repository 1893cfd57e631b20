# Two commands do everything from a fresh clone with only Python 3.11:
#   make demo   the main job: the paper scenario through the ROS 2 nodes, recorded to MCAP
#   make test   linters + the whole test suite (make test-fast: no DDS, no subprocess)
# DEMO_ARGS passes ROS arguments: make demo DEMO_ARGS='-p duration:=12.0 -p fault_time:=4.0'
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV   := .venv
BIN    := $(VENV)/bin
EXECUTABLES := dtdo controller quad_plant_sim reference recorder demo px4_bridge
STAMP  := $(VENV)/.installed-$(shell cat requirements.txt setup.py tools/build_msgs.py third_party/*/CMakeLists.txt third_party/*/package.xml third_party/*/msg/*.msg | sha1sum | cut -c1-12)
export AMENT_PREFIX_PATH := $(abspath $(VENV))
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST
export MPLBACKEND := Agg

.PHONY: demo sim test test-fast bench clean

$(STAMP): requirements.txt setup.py tools/build_msgs.py
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --disable-pip-version-check -q -r requirements.txt
	$(BIN)/pip install --disable-pip-version-check -q --no-deps --no-build-isolation -e .
	# setup.cfg puts the executables in lib/dtdo_attitude (where ros2 run looks); link them
	# onto the venv's PATH too, so .venv/bin/dtdo works as the README shows.
	for exe in $(EXECUTABLES); do ln -sf ../lib/dtdo_attitude/$$exe $(BIN)/$$exe; done
	# The wheels carry no tf2_msgs (quad_plant_sim broadcasts /tf) and no px4_msgs
	# (px4_bridge): build them from third_party/.
	$(BIN)/python tools/build_msgs.py
	rm -f $(VENV)/.installed-* && touch $@

demo: $(STAMP)
	$(BIN)/python -m dtdo_attitude.ros.demo --ros-args -p output_dir:=runs $(DEMO_ARGS)

sim: $(STAMP)
	$(BIN)/dtdo sim --scenario paper --out runs/offline_paper --json -

# The ament linters run as tests (test/test_flake8.py, test/test_pep257.py).
test: $(STAMP)
	$(BIN)/python -m pytest -q -p no:cacheprovider test

# The edit-test loop: everything that needs no DDS, no subprocess and no whole flight
# (under a minute; `make test` runs them all).
test-fast: $(STAMP)
	$(BIN)/python -m pytest -q -p no:cacheprovider -m 'not dds and not slow' test

bench: $(STAMP)
	$(BIN)/dtdo bench

clean:
	rm -rf $(VENV) build install log runs
