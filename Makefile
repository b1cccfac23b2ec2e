# Two commands on a fresh machine (see README):
#   make run    the main job: the scripted ISS test session with the shipped model (creates .venv if missing)
#   make test   the test suite (what .ci/run calls)
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: run test venv lint bench

$(STAMP): setup.py package.xml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e ".[ros,learning,dataset,analysis,test,peer]"
	touch $(STAMP)

venv: $(STAMP)

run: $(STAMP)
	$(VENV)/bin/planner-scp mission config/missions/iss_conops.yaml --bag-root bags --report reports/iss_conops

test: $(STAMP)
	$(PY) -m pytest -q test

lint: $(STAMP)
	$(PY) -m pytest -q test/architecture/test_lint.py
