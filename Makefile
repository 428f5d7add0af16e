# The README's two commands: `make demo` and `make test`. Both create .venv on first use.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.skin_reflex-installed

.PHONY: demo test lint bench clean

$(STAMP): requirements.txt setup.py package.xml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip==25.3
	$(PY) -m pip install --quiet -r requirements.txt
	$(PY) -m pip install --quiet --no-deps --no-build-isolation -e .
	touch $(STAMP)

demo: $(STAMP)
	$(PY) -m skin_reflex demo --out demo_report

test: $(STAMP)
	ROS_PYTHON_CHECK_FIELDS=1 $(PY) -m pytest test

lint: $(STAMP)
	$(PY) -m pytest test/test_flake8.py test/test_pep257.py

bench: $(STAMP)
	$(PY) bench/bench_sim_bridge.py --seconds 10 --busy

clean:
	rm -rf $(VENV) build install log demo_report .pytest_cache
