# dmp_recognition: two commands do everything on a fresh Debian bookworm machine (as root).
#   make demo   set up if needed, then run the demo on simulated hardware
#   make test   set up if needed, then lint + pytest + rostest
SHELL := /bin/bash
.ONESHELL:
.SHELLFLAGS := -eo pipefail -c
ENV := source tools/env.sh
DEMO_ARGS ?=

.PHONY: setup demo test lint typecheck pytest rostest reproduce compare bench fuzz fault soak install lcm-spy clean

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
	python -m pytest -q --durations=10 test

rostest: setup
	$(ENV)
	bash tools/run_rostests.sh

test: setup
	$(ENV)
	ruff check . scripts/*
	ruff format --check . scripts/*
	mypy
	python -m pytest -q --durations=10 test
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
