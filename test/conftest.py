"""Shared fixtures: an isolated ROS domain per test module, real node processes, a client."""

import os
import tempfile

import pytest

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('ROS_PYTHON_CHECK_FIELDS', '1')
# the nodes' per-user files (the default map, ros2 logs) go to a folder of this run's
os.environ['ROS_HOME'] = tempfile.mkdtemp(prefix='skin_reflex_test_ros_home_')


# `make test` runs the node and system modules on two workers, a module at a time each
# (--dist loadfile), in collection order (the Makefile turns off xdist's own order, most
# tests first, which started the long modules of three tests last). The longest modules
# start first, so that the two workers end together on short ones rather than one running
# a long module alone at the end. Longest first, by their time in the suite
# (doc/benchmarks.md); the others follow in collection order.
LONGEST_FIRST = (
    'test/system/test_explore_react.py',
    'test/system/test_ros_user.py',
    'test/system/test_cli_explore.py',
    'test/node/test_map_server_node.py',
    'test/system/test_map_rebuild_and_replay.py',
    'test/system/test_skin_branches.py',
    'test/system/test_bag.py',
    'test/node/test_reflex_mixer_node.py',
    'test/node/test_fuzz.py',
)


def pytest_collection_modifyitems(config, items):
    """Put the modules of LONGEST_FIRST first, in its order (a stable sort)."""
    rank = {}
    for k, path in enumerate(LONGEST_FIRST):
        if not (config.rootpath / path).is_file():
            raise pytest.UsageError(f'test/conftest.py: LONGEST_FIRST names {path}, which '
                                    'does not exist')
        rank[path] = k
    items.sort(key=lambda item: rank.get(item.nodeid.partition('::')[0], len(rank)))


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
    from skin_reflex.ros.client import GraphClient
    bringup = Bringup(domain_id, str(tmp_path_factory.mktemp('logs')))
    client = GraphClient(env_domain_id=domain_id)
    try:
        yield bringup, client
    finally:
        client.close()
        bringup.stop()
