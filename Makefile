# hand_retarget_ros — developer entry points. `make demo`, `make test`, `make bench`.
SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
PIP := $(VENV)/bin/pip
STAMP := $(VENV)/.stamp
TF2_STAMP := $(VENV)/.tf2_msgs.stamp
SHARE := $(VENV)/share/hand_retarget_ros

# ROS environment for the demo and the tests: ament_index resolves packages from the venv
# (the ros-jazzy-* wheels and our own data_files install there); DDS discovery stays on loopback.
RUN_ENV := AMENT_PREFIX_PATH=$(CURDIR)/$(VENV) ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST

.PHONY: all venv lock demo lint test bench bench-deps clean distclean

all: test

venv: $(STAMP) $(TF2_STAMP)

$(VENV)/bin/python:
	$(PYTHON) -m venv $(VENV)

# Installs are pinned by requirements.lock (a constraints file: the exact versions `make test` passed with;
# `make lock` rewrites it from .venv). torch goes first so that nothing later pulls in another build (the
# CPU build where the index has it). requirements-ros.txt holds the ros-jazzy-* wheels (no ROS install here).
# An editable install (PEP 660) skips setup.py's data_files, so the ament index marker and the
# share/ files are linked into the venv by hand, as `colcon build --symlink-install` would do:
# get_package_share_directory('hand_retarget_ros') then sees the live config/ of this checkout.
# The stamp makes this a no-op until a requirement, the lock, setup.py, setup.cfg or package.xml changes.
REQUIREMENTS := requirements.txt requirements-ros.txt requirements-interfaces.txt requirements-test.txt
LOCK := requirements.lock

$(STAMP): $(REQUIREMENTS) $(LOCK) setup.py setup.cfg package.xml | $(VENV)/bin/python
	$(PIP) install -c $(LOCK) torch
	$(PIP) install -c $(LOCK) $(addprefix -r ,$(REQUIREMENTS))
	$(PIP) install -e . --no-deps
	mkdir -p $(VENV)/share/ament_index/resource_index/packages $(SHARE)
	touch $(VENV)/share/ament_index/resource_index/packages/hand_retarget_ros
	ln -sfn $(CURDIR)/package.xml $(SHARE)/package.xml
	rm -rf $(SHARE)/config $(SHARE)/launch $(SHARE)/urdf
	ln -sfn $(CURDIR)/config $(SHARE)/config
	ln -sfn $(CURDIR)/urdf $(SHARE)/urdf
	if [ -d launch ]; then ln -sfn $(CURDIR)/launch $(SHARE)/launch; fi
	touch $@

# tf2_msgs (TFMessage) generated into the venv from interfaces/tf2_msgs (no wheel of it exists): live /tf and
# /tf_static without a ROS install. ~1 min once; cached by its own stamp (a hash of the sources). Where it cannot be
# built (no cmake or compiler) the venv is still usable: the nodes log one line and keep /sim/transforms only.
$(TF2_STAMP): $(STAMP) scripts/build_tf2_msgs.sh interfaces/tf2_msgs/CMakeLists.txt interfaces/tf2_msgs/package.xml \
		interfaces/tf2_msgs/msg/TFMessage.msg
	scripts/build_tf2_msgs.sh $(VENV) || echo "make venv: tf2_msgs not built (see above): no live /tf in this venv"

# Rewrites requirements.lock from what .venv has installed now: the closure of the requirement files, read from
# the installed metadata. The benchmark extras are installed first (as `make bench-deps` does, from pip's usual
# index; nothing else is fetched) so that they are pinned too. Not through the stamp: a requirement file changed
# on purpose is locked as installed.
# To move to newer versions: upgrade them in .venv (e.g. `.venv/bin/pip install -U -r requirements.txt`),
# run `make test`, then `make lock`, and commit the lock.
LOCKED := $(REQUIREMENTS) requirements-bench.txt

lock: | $(VENV)/bin/python
	$(PIP) install -r requirements-bench.txt
	$(VENV)/bin/python scripts/lock.py -o $(LOCK) $(LOCKED)
	if [ -f $(STAMP) ]; then touch $(STAMP); fi

demo: venv
	$(RUN_ENV) scripts/demo.sh

# ruff's settings are in pyproject.toml (line length 120, rules E W F I B, double quotes)
LINT_PATHS := src test bench scripts

lint: venv
	$(VENV)/bin/ruff check $(LINT_PATHS)
	$(VENV)/bin/ruff format --check $(LINT_PATHS)

test: venv lint
	$(RUN_ENV) MUJOCO_GL=egl $(VENV)/bin/python -m pytest -q test

# benchmark-only extras (dex-retargeting for bench/bench_ik.py); the torch pin in the file keeps the CPU build,
# the lock the versions the benchmarks ran with
bench-deps: venv
	$(PIP) install -c $(LOCK) -r requirements-bench.txt
	$(PIP) check

bench: venv bench-deps
	$(RUN_ENV) MUJOCO_GL=egl bench/run_all.sh

clean:
	rm -rf build install log .pytest_cache bench/out src/*.egg-info *.egg-info
	rm -f bags/demo_in.mcap bags/demo_out.mcap
	find . -path ./$(VENV) -prune -o -name __pycache__ -type d -prune -exec rm -rf {} +

distclean: clean
	rm -rf $(VENV)
