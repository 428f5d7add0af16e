"""
ROS domains of their own for tests and benches, apart from every other run on the machine.

Two runs of the suite on one machine (a developer's beside CI) would otherwise share
domains and UDP ports, and each would command the other's nodes: ``next_domain_id``
holds a lock file per domain while this process lives.
"""

import fcntl
import itertools
import os
import tempfile

_domains = itertools.count(10 + (os.getpid() % 60) * 3)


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
