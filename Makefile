# dmp_recognition: two commands do everything on a fresh Debian bookworm machine (as root).
#   make demo   set up if needed, then run the demo on simulated hardware
#   make test   set up if needed, then lint + pytest + rostest
SHELL := /bin/bash
.ONESHELL:
.SHELLFLAGS := -eo pipefail -c
ENV := source tools/env.sh
DEMO_ARGS ?=
# pytest-xdist workers for make test / make pytest (auto: one per CPU; 0: the tests run in make's own process)
PYTEST_WORKERS ?= auto

.PHONY: setup demo test test-real-yarp lint typecheck pytest rostest reproduce compare bench fuzz fault soak install lcm-spy clean

setup:
	bash tools/bootstrap.sh

demo: setup
	$(ENV)
	python -m dmp_recognition.cli.demo $(DEMO_ARGS)

reproduce: setup
	$(ENV)
	python -m dmp_recognition.cli.reproduce

compare: setup
	$(ENV)
	python -m dmp_recognition.cli.compare

lint: setup
	$(ENV)
	ruff check . scripts/*
	ruff format --check . scripts/*

typecheck: setup
	$(ENV)
	mypy

pytest: setup
	$(ENV)
	python -m pytest -q -n $(PYTEST_WORKERS) --durations=10 test

# make test-real-yarp: the YARP backend and the fake against real YARP programs (needs YARP; see docs/icub.md)
test-real-yarp: setup
	$(ENV)
	DMP_REQUIRE_REAL_YARP=1 python -m pytest -q test/test_robot_yarp_likeness.py

rostest: setup
	$(ENV)
	bash tools/run_rostests.sh

test: setup
	$(ENV)
	ruff check . scripts/*
	ruff format --check . scripts/*
	mypy
	python -m pytest -q -n $(PYTEST_WORKERS) --durations=10 test
	bash tools/run_rostests.sh

bench: setup
	$(ENV)
	for b in bench/bench_*.py; do echo "== $$b"; python "$$b"; done

# make fuzz: 1,000,000 inputs per target, each target bounded to FUZZ_SECONDS of wall time
FUZZ_SECONDS ?= 1800
fuzz: setup
	$(ENV)
	for f in bench/fuzz_*.py; do echo "== $$f"; python "$$f" --inputs 1000000 --seconds $(FUZZ_SECONDS); done

# make install: the catkin install space in build/ws/install (what a released package gives)
install: setup
	$(ENV)
	cd build/ws && catkin_make install -DPYTHON_EXECUTABLE=$(CURDIR)/.venv/bin/python

# make lcm-spy: lcm-spy with the package's LCM types (needs a Java runtime and a display)
lcm-spy: setup
	$(ENV)
	bash tools/lcm_spy.sh $(SPY_ARGS)

# make fault: the relay gone 1 s of every 3 s for 2 minutes on TCP, UDP and a pty; every loss counted
fault: setup
	$(ENV)
	python bench/fault_mocap.py

soak: setup
	$(ENV)
	python bench/soak_demo.py --minutes 30 --speed 4

clean:
	rm -rf build
