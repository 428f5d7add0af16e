"""
ROS domains of their own for the demo, the tests and the benches, apart from every other run.

Two runs of the suite on one machine (a developer's beside CI) would otherwise share
domains and UDP ports, and each would command the other's nodes: ``next_domain_id``
holds a lock file per domain while this process lives.
"""

import fcntl
import itertools
import os
import tempfile

from skin_reflex.ros.parameters.schema import SKIN_PORT_BASE

_domains = itertools.count(10 + (os.getpid() % 60) * 3)


FIRST, COUNT = 10, 190     # the domains handed out: 10 .. 199


def dds_ports(domain):
    """
    Return the range of UDP ports Fast DDS takes for a domain: 7400 + 250 d and up.

    Within it are each participant's unicast ports (+10 + 2 pid, +11 + 2 pid); on
    LOCALHOST a domain's discovery announcements go to those of every participant id in
    range, whether or not one is there.
    """
    return range(7400 + 250 * domain, 7400 + 250 * (domain + 1))


def meets_skin_ports(domain):
    """
    Return True when a domain's DDS ports hold the default skin port of a handed-out one.

    A node's default skin port is ``SKIN_PORT_BASE`` + its domain id: a system in such a
    domain would take, or announce onto, the skin port of another system's domain.
    """
    ports = dds_ports(domain)
    return any(SKIN_PORT_BASE + d in ports for d in range(FIRST, FIRST + COUNT))


# the domain ids this process holds: a lock file each, released when the process ends
_held = []


def next_domain_id():
    """
    Return a ROS domain id that no other test module uses, of this run or of another.

    Two runs of the suite on one machine (a developer's beside CI) would otherwise share
    domains and UDP ports, and each would command the other's nodes: a lock file per
    domain, held while this process lives, keeps them apart.
    """
    for _ in range(COUNT):
        domain = FIRST + (next(_domains) - FIRST) % COUNT
        if meets_skin_ports(domain):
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
