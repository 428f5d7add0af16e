"""Shared fixtures: an isolated ROS domain per test module, real node processes, a client."""

import atexit
import os
import shutil
import tempfile

import pytest

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
# one BLAS thread, as the nodes have (skin_reflex/nodes/__init__.py): the tiers run side
# by side on the two cores, and OpenBLAS's own threads would only contend with them
for _variable in ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS', 'MKL_NUM_THREADS'):
    os.environ.setdefault(_variable, '1')
os.environ.setdefault('ROS_PYTHON_CHECK_FIELDS', '1')
# the nodes' per-user files (the default map, ros2 logs) go to a folder of this run's,
# which goes with the run (each pytest process, each xdist worker, has its own): the
# nodes' output the tests read is in the Bringup's log folder, under pytest's basetemp
ROS_HOME = os.environ['ROS_HOME'] = tempfile.mkdtemp(prefix='skin_reflex_test_ros_home_')
atexit.register(shutil.rmtree, ROS_HOME, ignore_errors=True)


def pytest_report_header(config):
    import numpy
    import scipy
    return f'numpy {numpy.__version__}, scipy {scipy.__version__}'


@pytest.fixture(scope='module')
def domain_id():
    from skin_reflex.bringup.domains import next_domain_id
    return next_domain_id()


@pytest.fixture(scope='module')
def graph(domain_id, tmp_path_factory):
    """Yield (bringup, client) in one isolated domain; stop every node afterwards."""
    from skin_reflex.bringup.processes import Bringup
    from skin_reflex.clients.graph_client import GraphClient
    bringup = Bringup(domain_id, str(tmp_path_factory.mktemp('logs')))
    client = GraphClient(env_domain_id=domain_id)
    try:
        yield bringup, client
    finally:
        client.close()
        bringup.stop()
