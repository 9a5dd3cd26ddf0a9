# manip_learning_ros: `make demo` and `make test` set everything up from a fresh clone (see README.md).
SHELL := /bin/bash
.SHELLFLAGS := -eo pipefail -c
PYTHON ?= python3
VENV := .venv
# DDS traffic never leaves this machine; each checkout can pick its own domain.
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST
export ROS_DOMAIN_ID ?= 57
ENV := source scripts/env.sh &&
COLCON_ARGS := --cmake-args -DBUILD_TESTING=OFF -DPython3_EXECUTABLE=$(CURDIR)/$(VENV)/bin/python

MSG_SOURCES := $(shell find msg_defs -type f)
PKG_SOURCES := setup.py setup.cfg package.xml $(shell find config launch models data resource -type f 2>/dev/null)

.PHONY: setup demo test bench evidence learn-subgoals clean

setup: install/.pkg.stamp

$(VENV)/.requirements.stamp: requirements.txt scripts/fix_ros_wheel_cmake.py
	test -x $(VENV)/bin/python || $(PYTHON) -m venv $(VENV)
	touch $(VENV)/COLCON_IGNORE
	$(VENV)/bin/python -m pip install -q --disable-pip-version-check -r requirements.txt
	$(VENV)/bin/python scripts/fix_ros_wheel_cmake.py $(VENV)
	touch $@

install/.msgs.stamp: $(VENV)/.requirements.stamp $(MSG_SOURCES)
	$(ENV) colcon build --packages-select manip_learning_msgs $(COLCON_ARGS)
	touch $@

install/.pkg.stamp: install/.msgs.stamp $(PKG_SOURCES)
	$(ENV) colcon build --symlink-install --packages-select manip_learning_ros $(COLCON_ARGS)
	touch $@

demo: setup
	$(ENV) python scripts/demo.py

test: setup
	$(ENV) python -m pytest test

# every script runs; the target fails at the end if one of them failed
bench: setup
	$(VENV)/bin/python -m pip install -q --disable-pip-version-check -r requirements-bench.txt
	$(ENV) status=0; for s in scripts/bench_*.py; do echo "== $$s"; python $$s || status=1; done; exit $$status

# chapter 4's held-out table per task: the loop's evidence_ch4 is the microwave's, pick-and-place's follows
evidence: setup
	$(VENV)/bin/python -m pip install -q --disable-pip-version-check -r requirements-bench.txt
	$(ENV) status=0; for s in scripts/evidence_*.py; do echo "== $$s"; python $$s || status=1; done; \
		echo "== scripts/evidence_ch4.py --task pick_place"; \
		python scripts/evidence_ch4.py --task pick_place --parts held_out perception --out report/ch4/pick_place || status=1; \
		exit $$status

# Algorithm 3 on the thesis' full 625-state grid (resumable: finished states are kept); replaces the shipped
# policy. STRIDE=2 learns on the 81-state grid instead, WORKERS sets the local pool size, ITERATIONS the
# updates per state. The shipped policy: STRIDE=2 ITERATIONS=3 (README, chapter 4).
STRIDE ?= 1
WORKERS ?= 2
ITERATIONS ?= 2
learn-subgoals: setup
	$(ENV) python scripts/learn_subgoals.py --grid-stride $(STRIDE) --iterations $(ITERATIONS) --workers $(WORKERS) --resume \
		--out data/subgoal_policies/microwave.json

clean:
	rm -rf build install log report
