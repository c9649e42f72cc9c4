# Set-up, tests and demo of the concentric tube robot project.
#
# A fresh clone needs only python3 (3.10-3.13, with its C headers), cmake, a C/C++ compiler
# and make: `make test` creates .venv, installs the pinned ROS 2 Jazzy wheels and the rest of
# requirements.txt, builds the interface package src/ctr_interfaces into the venv and installs
# ctr_core, the node packages and ctr_training (editable). No ROS installation and no
# `source` of any setup file is needed.
#
# Stamp files under .venv/.stamps make a second `make setup` a no-op; each stamp depends on
# the files that feed its step, so editing requirements.txt, a .msg/.srv file or ctr_core's
# packaging metadata redoes only what depends on it.

SHELL := bash
.SHELLFLAGS := -eu -o pipefail -c
.DEFAULT_GOAL := test
.DELETE_ON_ERROR:

PYTHON ?= python3
PIP_VERSION := 26.3

VENV := .venv
VENV_ABS := $(abspath $(VENV))
VPY := $(VENV)/bin/python
STAMPS := $(VENV)/.stamps
BUILD := build

IFACE_DIR := src/ctr_interfaces
IFACE_BUILD := $(BUILD)/venv/ctr_interfaces
IFACE_SRC := $(IFACE_DIR)/package.xml $(IFACE_DIR)/CMakeLists.txt \
	$(wildcard $(IFACE_DIR)/msg/*.msg $(IFACE_DIR)/srv/*.srv $(IFACE_DIR)/action/*.action)
CORE_DIR := src/ctr_core
CORE_META := $(CORE_DIR)/pyproject.toml $(CORE_DIR)/setup.py $(CORE_DIR)/setup.cfg

# Keep all ROS traffic on this machine (see shared notes); tests also get their own domain.
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST
# The venv's ros_wheels_bootstrapper.pth re-executes python with LD_LIBRARY_PATH set, unless
# this guard is inherited from another venv's process: never pass it on.
unexport _ROS_WHEELS_BOOTSTRAP_COMPLETE

.PHONY: setup test demo demo-model bench bench-loop lock clean

NODE_PACKAGES := ctr_ros_util ctr_sim_node ctr_trajectory_node ctr_policy_node ctr_bringup

setup: $(STAMPS)/requirements $(STAMPS)/ctr_interfaces $(STAMPS)/ctr_core \
	$(NODE_PACKAGES:%=$(STAMPS)/%) $(STAMPS)/kernels $(STAMPS)/ctr_training

# --- the virtual environment -------------------------------------------------------------
$(STAMPS)/venv:
	@$(PYTHON) -c 'import sys; v = sys.version_info[:2]; sys.exit(0 if (3, 10) <= v <= (3, 13) else \
		f"error: $(PYTHON) is Python {v[0]}.{v[1]}; the ROS 2 Jazzy wheels need 3.10-3.13 (make PYTHON=python3.11)")'
	@$(PYTHON) -c 'import pathlib, sys, sysconfig; h = pathlib.Path(sysconfig.get_paths()["include"], "Python.h"); \
		sys.exit(0 if h.is_file() else f"error: {h} is missing; install the Python headers (Debian: apt-get install python3-dev)")'
	@command -v cmake >/dev/null || { echo "error: cmake not found (Debian: apt-get install cmake)" >&2; exit 1; }
	@command -v c++ >/dev/null || { echo "error: no C++ compiler (Debian: apt-get install g++)" >&2; exit 1; }
	$(PYTHON) -m venv $(VENV)
	$(VPY) -m pip install --quiet pip==$(PIP_VERSION)
	@touch $(VENV)/COLCON_IGNORE  # colcon must not crawl the venv's share/ for packages
	@mkdir -p $(STAMPS) && touch $@

$(STAMPS)/requirements: requirements.txt constraints.txt $(STAMPS)/venv
	$(VPY) -m pip install --quiet -r requirements.txt
	$(VPY) -m pip check
	@touch $@

# --- the rosidl interface package, built with plain cmake into the venv prefix -------------
# Workarounds for the PyPI ROS wheels (shared notes, "Custom interfaces"):
#  1. the extra build packages are in requirements.txt;
#  2. the venv is the ament prefix: CMAKE_PREFIX_PATH and AMENT_PREFIX_PATH point at it;
#  3. tools/fix_rosidl_paths.py rewrites the wheel build host's Python/NumPy include dirs that
#     the wheels' *__rosidl_generator_pyExport.cmake files hard-code (idempotent).
# The build starts from an empty build dir each time (about 20 s), and the files of the
# previous install are removed first, so a deleted .msg does not linger in the venv.
$(STAMPS)/ctr_interfaces: $(STAMPS)/requirements $(IFACE_SRC) tools/fix_rosidl_paths.py
	$(VPY) tools/fix_rosidl_paths.py
	@if [ -f $(IFACE_BUILD)/install_manifest.txt ]; then \
		tr '\n' '\0' < $(IFACE_BUILD)/install_manifest.txt | xargs -0 rm -f; fi
	rm -rf $(IFACE_BUILD)
	env VIRTUAL_ENV=$(VENV_ABS) PATH="$(VENV_ABS)/bin:$$PATH" \
		CMAKE_PREFIX_PATH=$(VENV_ABS) AMENT_PREFIX_PATH=$(VENV_ABS) \
		cmake -S $(IFACE_DIR) -B $(IFACE_BUILD) --log-level=WARNING \
		-DCMAKE_BUILD_TYPE=Release -DBUILD_TESTING=OFF \
		-DCMAKE_INSTALL_PREFIX=$(VENV_ABS) \
		-DPython3_EXECUTABLE=$(VENV_ABS)/bin/python -DPYTHON_EXECUTABLE=$(VENV_ABS)/bin/python
	env VIRTUAL_ENV=$(VENV_ABS) PATH="$(VENV_ABS)/bin:$$PATH" \
		cmake --build $(IFACE_BUILD) --parallel $$(nproc) > $(IFACE_BUILD)/build.log 2>&1 \
		|| { tail -n 40 $(IFACE_BUILD)/build.log; echo "error: see $(IFACE_BUILD)/build.log" >&2; exit 1; }
	cmake --install $(IFACE_BUILD) > $(IFACE_BUILD)/install.log
	env -u PYTHONPATH -u AMENT_PREFIX_PATH -u LD_LIBRARY_PATH \
		$(VPY) -c 'from ctr_interfaces.msg import JointDelta; print("ctr_interfaces:", JointDelta())'
	@touch $@

# --- ctr_core: plain Python, installed editable (source edits need no reinstall) -----------
$(STAMPS)/ctr_core: $(STAMPS)/requirements $(CORE_META)
	$(VPY) -m pip install --quiet --no-deps --editable $(CORE_DIR)
	@touch $@

# --- ctr_training: the offline training package (training/ctr_training), editable, with its
# console scripts (ctr-train, ctr-evaluate, ctr-experiment, ...) in .venv/bin.
$(STAMPS)/ctr_training: $(STAMPS)/ctr_core training/pyproject.toml
	$(VPY) -m pip install --quiet --no-deps --editable training
	@touch $@

# --- the model's numba kernels, compiled into the on-disk cache beside ctr_core's source, so
# that no node start-up, test or demo spends a minute compiling them (about 50 s here).
$(STAMPS)/kernels: $(STAMPS)/ctr_core $(CORE_DIR)/ctr_core/_solver.py $(CORE_DIR)/ctr_core/robot.py
	$(VPY) -m ctr_core.kernels
	@touch $@

# --- the ROS node packages (ament_python): editable, so their console scripts land in
# .venv/bin (ros2 run on a ROS install finds them under install/<pkg>/lib/<pkg> after colcon).
$(STAMPS)/ctr_%: src/ctr_%/setup.py src/ctr_%/setup.cfg src/ctr_%/package.xml \
		$(STAMPS)/ctr_core $(STAMPS)/ctr_interfaces
	$(VPY) -m pip install --quiet --no-deps --no-build-isolation --editable src/ctr_$*
	@touch $@

# --- everyday targets ---------------------------------------------------------------------
# Two pytest-xdist workers, each test file (or test class) on one, so that its fixtures (a
# colcon workspace, a Ray instance) are built once. ROS_DOMAIN_ID: a random one unless given;
# each worker reserves a free domain of its own (the given one if free), so that no two runs
# see each other.
test: setup
	ROS_DOMAIN_ID=$${ROS_DOMAIN_ID:-$$((RANDOM % 100 + 1))} $(VPY) -m pytest -q -n 2 --dist loadscope \
		--durations=20 tests

# The closed loop (sim with the paper's noise, shipped robust policy, circle, recorder) in
# lockstep for 45 s of sim time; prints `mean tracking error: X mm` last, the same on every run.
# DEMO_ARGS, e.g. controller:=jacobian, policy:=ego_decay, --realtime (wall-clock time).
demo: setup
	$(VPY) -m ctr_bringup.demo $(DEMO_ARGS)

# The kinematic model alone: home tip, equilibria of a multistable configuration, a snap.
demo-model: setup
	$(VPY) -m ctr_core.demo

bench: setup
	$(VPY) benchmarks/bench_kinematics.py

# Closed loop over ROS: rate, latency, step time, tracking (policy and jacobian side by side).
bench-loop: setup
	ROS_DOMAIN_ID=$${ROS_DOMAIN_ID:-$$((RANDOM % 100 + 1))} $(VPY) benchmarks/bench_loop.py

# Regenerate constraints.txt (every package, exact versions) from requirements.txt alone, in
# a scratch venv; run after changing a pin, then `make setup`.
LOCK_VENV := $(BUILD)/lock-venv
lock:
	rm -rf $(LOCK_VENV)
	$(PYTHON) -m venv $(LOCK_VENV)
	$(LOCK_VENV)/bin/python -m pip install --quiet pip==$(PIP_VERSION)
	grep -v '^-c ' requirements.txt > $(BUILD)/requirements-unlocked.txt
	$(LOCK_VENV)/bin/python -m pip install --quiet -r $(BUILD)/requirements-unlocked.txt
	$(LOCK_VENV)/bin/python tools/freeze_constraints.py > $(BUILD)/constraints.txt
	mv $(BUILD)/constraints.txt constraints.txt
	rm -rf $(LOCK_VENV) $(BUILD)/requirements-unlocked.txt

clean:
	rm -rf $(VENV) $(BUILD) install log .pytest_cache $(CORE_DIR)/*.egg-info
	find . -path ./.git -prune -o -name __pycache__ -type d -prune -exec rm -rf {} +
