# The two commands of the README are `make demo` and `make test`; each sets up .venv first.
SHELL := /bin/bash
PY := .venv/bin/python
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST

.PHONY: setup demo test bench
setup:
	@bash scripts/setup.sh

demo: setup
	@.venv/bin/hums fly --demo

test: setup
	@$(PY) -m pytest -q tests

bench: setup
	@$(PY) -m hums_mmae.cli bench --json
