# dmp_recognition: two commands do everything on a fresh Debian bookworm machine (as root).
#   make demo   set up if needed, then run the demo on simulated hardware
#   make test   set up if needed, then lint + pytest + rostest
SHELL := /bin/bash
.ONESHELL:
.SHELLFLAGS := -eo pipefail -c
ENV := source tools/env.sh
DEMO_ARGS ?=

.PHONY: setup demo test lint pytest rostest reproduce compare bench fuzz soak clean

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
	ruff check .

pytest: setup
	$(ENV)
	python -m pytest -q test

rostest: setup
	$(ENV)
	bash tools/run_rostests.sh

test: setup
	$(ENV)
	ruff check .
	python -m pytest -q test
	bash tools/run_rostests.sh

bench: setup
	$(ENV)
	for b in bench/bench_*.py; do echo "== $$b"; python "$$b"; done

fuzz: setup
	$(ENV)
	for f in bench/fuzz_*.py; do echo "== $$f"; python "$$f"; done

soak: setup
	$(ENV)
	python bench/soak_demo.py --minutes 30 --speed 4

clean:
	rm -rf build
