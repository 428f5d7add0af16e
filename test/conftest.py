"""Shared fixtures: an isolated ROS domain per test module, real node processes, a client."""

import fcntl
import itertools
import os
import tempfile

import pytest

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('ROS_PYTHON_CHECK_FIELDS', '1')
# the nodes' per-user files (the default map, ros2 logs) go to a folder of this run's
os.environ['ROS_HOME'] = tempfile.mkdtemp(prefix='skin_reflex_test_ros_home_')

_domains = itertools.count(10 + (os.getpid() % 60) * 3)


def pytest_report_header(config):
    import numpy
    import scipy
    return f'numpy {numpy.__version__}, scipy {scipy.__version__}'


# Fast DDS's ports of domain d are 7400 + 250 d and up (+10 + 2 pid and +11 + 2 pid: a
# participant's unicast metatraffic and user traffic; on LOCALHOST its discovery
# announcements go to those ports of every participant id in range, whether or not one
# is there). test_colcon_build puts the skin on 47500 + d: for domain 161 that is 47661,
# the port the domain's own first participant takes (seen in CI: "cannot listen on
# 127.0.0.1:47661: Address already in use"). The nodes' default skin port, 47800 + d for
# the test domains 10..199, lies in domain 161's range (47650-47899) and domain 162's
# (47900-48149): a test domain 162 announces onto another test's default skin ports
# (seen in CI: 4 foreign datagrams at a bridge of test_two_systems_in_two_domains_stay_
# apart that expects none). No other test domain meets a skin port
DDS_DOMAINS_ON_SKIN_PORT = {161, 162}

# the domain ids this process holds: a lock file each, released when the process ends
_held = []


def next_domain_id():
    """
    Return a ROS domain id that no other test module uses, of this run or of another.

    Two runs of the suite on one machine (a developer's beside CI) would otherwise share
    domains and UDP ports, and each would command the other's nodes: a lock file per
    domain, held while this process lives, keeps them apart.
    """
    for _ in range(190):
        domain = 10 + (next(_domains) - 10) % 190
        if domain in DDS_DOMAINS_ON_SKIN_PORT:
            continue
        lock = open(os.path.join(tempfile.gettempdir(), f'skin_reflex_test_domain_{domain}.lock'),
                    'w')
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            lock.close()
            continue
        _held.append(lock)
        return domain
    raise RuntimeError('every ROS domain 10..199 is held by another test run')


@pytest.fixture(scope='module')
def domain_id():
    return next_domain_id()


@pytest.fixture(scope='module')
def graph(domain_id, tmp_path_factory):
    """Yield (bringup, client) in one isolated domain; stop every node afterwards."""
    from skin_reflex.bringup import Bringup
    from skin_reflex.ros.client import GraphClient
    bringup = Bringup(domain_id, str(tmp_path_factory.mktemp('logs')))
    client = GraphClient(env_domain_id=domain_id)
    try:
        yield bringup, client
    finally:
        client.close()
        bringup.stop()
