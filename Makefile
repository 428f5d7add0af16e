# The README's two commands: `make demo` and `make test`. Both create .venv on first use.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.skin_reflex-installed
# Ubuntu 24.04's own numpy 1.26 and scipy 1.11, for the core and node tests
NOBLE_VENV := .venv-noble
NOBLE_STAMP := $(NOBLE_VENV)/.skin_reflex-installed
CORE_AND_NODE_TESTS := test/test_pattern.py test/test_weights.py test/test_smmap.py \
	test/test_reaction.py test/test_packet.py test/test_sim_skin.py test/test_polling.py \
	test/test_cdr.py test/test_counted_log.py test/test_compare.py test/test_kinematics.py \
	test/test_regression.py test/test_joint_names.py test/test_sim_clock.py \
	test/test_mmsg.py test/test_blas_threads.py test/test_scheduling.py test/test_node_main.py \
	test/test_kuka_sim_node.py test/test_skin_bridge.py test/test_map_server_node.py \
	test/test_reflex_mixer_node.py

.PHONY: demo test lint bench clean

$(STAMP): requirements.txt setup.py package.xml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip==25.3
	$(PY) -m pip install --quiet -r requirements.txt
	$(PY) -m pip install --quiet --no-deps --no-build-isolation -e .
	touch $(STAMP)

$(NOBLE_STAMP): requirements-noble.txt setup.py package.xml
	test -x $(NOBLE_VENV)/bin/python || $(PYTHON) -m venv $(NOBLE_VENV)
	$(NOBLE_VENV)/bin/python -m pip install --quiet --upgrade pip==25.3
	$(NOBLE_VENV)/bin/python -m pip install --quiet -r requirements-noble.txt
	$(NOBLE_VENV)/bin/python -m pip install --quiet --no-deps --no-build-isolation -e .
	touch $(NOBLE_STAMP)

demo: $(STAMP)
	$(PY) -m skin_reflex demo --out demo_report

test: $(STAMP) $(NOBLE_STAMP)
	ROS_PYTHON_CHECK_FIELDS=1 $(PY) -m pytest test
	ROS_PYTHON_CHECK_FIELDS=1 $(NOBLE_VENV)/bin/python -m pytest $(CORE_AND_NODE_TESTS)

lint: $(STAMP)
	$(PY) -m pytest test/test_flake8.py test/test_pep257.py

bench: $(STAMP)
	$(PY) bench/bench_sim_bridge.py --seconds 10 --busy

clean:
	rm -rf $(VENV) $(NOBLE_VENV) build install log demo_report .pytest_cache
