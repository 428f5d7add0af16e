# The README's two commands: `make demo` and `make test`. Both create .venv on first use.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.skin_reflex-installed
# Ubuntu 24.04's own numpy 1.26 and scipy 1.11, for the ROS-free unit tier
NOBLE_VENV := .venv-noble
NOBLE_STAMP := $(NOBLE_VENV)/.skin_reflex-installed
# the environments are installed by uv, faster than pip (downloads side by side;
# doc/benchmarks.md); like pip --no-compile it writes no .pyc: tools/compile_imports.py
# does, for what is imported. Its links into the cache are copies: the cache may be on
# another file system. It trusts the system's certificates, as pip does
UV_PIN := uv==0.13.8
UV := uv pip install --quiet --link-mode=copy --native-tls
# the tiers, by folder: unit (no ROS), node (one node over DDS), system (processes), lint
PYTEST := ROS_PYTHON_CHECK_FIELDS=1 $(PY) -m pytest
# node and system modules three at a time on the two cores: two left the cores idle while
# their tests waited on processes, discovery and the sim's pace (doc/benchmarks.md)
PARALLEL := -n 3 --dist loadfile

.PHONY: demo test unit unit-noble node system lint bench clean

$(STAMP): requirements.txt setup.py package.xml tools/compile_imports.py
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet $(UV_PIN)
	$(VENV)/bin/$(UV) --python $(PY) -r requirements.txt
	$(VENV)/bin/$(UV) --python $(PY) --no-deps --no-build-isolation -e .
	# what the package and the tests load, compiled once (not all of site-packages, as pip
	# would): where PYTHONDONTWRITEBYTECODE is set, each process would compile it again
	$(PY) tools/compile_imports.py
	touch $(STAMP)

$(NOBLE_STAMP): requirements-noble.txt setup.py package.xml tools/compile_imports.py
	test -x $(NOBLE_VENV)/bin/python || $(PYTHON) -m venv $(NOBLE_VENV)
	$(NOBLE_VENV)/bin/python -m pip install --quiet $(UV_PIN)
	$(NOBLE_VENV)/bin/$(UV) --python $(NOBLE_VENV)/bin/python -r requirements-noble.txt
	# Pinocchio's wheels, as pinned in requirements.txt, without their numpy>=2 pin: the
	# stand-in for ros-jazzy-pinocchio, which Noble builds against its numpy 1.26
	grep -E '^(pin|libpinocchio|eigenpy|coal|libcoal|cmeel[a-z0-9-]*)==' requirements.txt | \
		xargs $(NOBLE_VENV)/bin/$(UV) --python $(NOBLE_VENV)/bin/python --no-deps
	$(NOBLE_VENV)/bin/$(UV) --python $(NOBLE_VENV)/bin/python --no-deps --no-build-isolation -e .
	$(NOBLE_VENV)/bin/python tools/compile_imports.py --no-ros
	touch $(NOBLE_STAMP)

demo: $(STAMP)
	$(PY) -m skin_reflex demo --out demo_report

# the two environments are made side by side, then the unit tier runs in both side by side
# (each one's output printed whole when it ends), then the other tiers
test:
	$(MAKE) --no-print-directory -j2 $(STAMP) $(NOBLE_STAMP)
	$(MAKE) --no-print-directory -j2 --output-sync=target unit unit-noble
	$(PYTEST) $(PARALLEL) test/lint test/node test/system

unit: $(STAMP)
	SKIN_REFLEX_NO_ROS=1 $(PYTEST) test/unit

unit-noble: $(NOBLE_STAMP)
	SKIN_REFLEX_NO_ROS=1 $(NOBLE_VENV)/bin/python -m pytest test/unit

node: $(STAMP)
	$(PYTEST) $(PARALLEL) test/node

system: $(STAMP)
	$(PYTEST) $(PARALLEL) test/system

lint: $(STAMP)
	$(PYTEST) test/lint

bench: $(STAMP)
	$(PY) bench/bench_sim_bridge.py --seconds 10 --busy

clean:
	rm -rf $(VENV) $(NOBLE_VENV) build install log demo_report .pytest_cache
