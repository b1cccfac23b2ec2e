# Two commands on a fresh machine (see README):
#   make run    the main job: the scripted ISS test session with the shipped model (creates .venv if missing)
#   make test   the test suite (what .ci/run calls)
# Both run their ROS nodes on a private ROS_DOMAIN_ID with the loopback-only DDS profile, chosen
# explicitly (python -m planner_scp.ros.env run -- ...; the test session: test/conftest.py).
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

COLCON_VENV := .colcon-venv
COLCON_STAMP := $(COLCON_VENV)/.installed

.PHONY: run test venv lint bench colcon

$(STAMP): setup.py package.xml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e ".[ros,learning,dataset,analysis,test,peer,ipm]"
	touch $(STAMP)

venv: $(STAMP)

# colcon from pip in a venv of its own (setuptools < 80), for test/system/test_colcon.py; its Python also sees
# .venv's packages (a .pth after its own), so that `colcon test` finds the dependencies. Best effort: where
# it cannot be installed the colcon test is skipped.
$(COLCON_STAMP): $(STAMP)
	test -x $(COLCON_VENV)/bin/python || $(PYTHON) -m venv $(COLCON_VENV)
	if $(COLCON_VENV)/bin/pip install -q "setuptools<80" colcon-common-extensions; then \
	  $(PY) -c 'import site; print(site.getsitepackages()[0])' > \
	    "$$($(COLCON_VENV)/bin/python -c 'import site; print(site.getsitepackages()[0])')/planner_scp_runtime.pth" && \
	  touch $(COLCON_STAMP); \
	else echo "colcon could not be installed: test/system/test_colcon.py will be skipped"; fi

colcon: $(COLCON_STAMP)

run: $(STAMP)
	$(PY) -m planner_scp.ros.env run -- $(VENV)/bin/planner-scp mission config/missions/iss_conops.yaml \
	  --bag-root bags --report reports/iss_conops

test: $(STAMP)
	-@$(MAKE) --no-print-directory colcon
	$(PY) -m pytest -q test

lint: $(STAMP)
	$(PY) -m pytest -q test/architecture/test_lint.py
