"""The whole system started as processes in a ROS domain of its own, for demo and explore."""

import contextlib
import os

PROGRESS = '/pose_explorer/progress'


def isolated_domain():
    """
    Return a ROS domain id and a UDP port for a graph of our own on this machine.

    The domain is held (``bringup.domains``) while this process lives, against every other
    run of the command line, of the tests and of the benches; the port is the nodes'
    default for it. A domain from the process id alone can be a test's: the explorer
    would see the test's joint states beside the sim's and explore nothing.
    """
    from skin_reflex.bringup.domains import next_domain_id
    from skin_reflex.ros.parameters.schema import SKIN_PORT_BASE
    domain = next_domain_id()
    return domain, SKIN_PORT_BASE + domain


@contextlib.contextmanager
def running_system(out_dir, **system):
    """Run the system in an isolated domain for a with-block; yield (bringup, client)."""
    from skin_reflex.bringup.processes import Bringup, start_system
    from skin_reflex.clients.graph_client import GraphClient
    from std_msgs.msg import String
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    domain, port = isolated_domain()
    bringup = start_system(Bringup(domain, os.path.join(out_dir, 'logs')), port, **system)
    client = GraphClient('skin_reflex_cli', env_domain_id=domain)
    try:
        client.subscribe(String, PROGRESS,
                         on_message=lambda m: print(f'  {m.data}', flush=True))
        yield bringup, client
    finally:
        client.close()
        bringup.stop()


def explore_poses(client, timeout_s):
    """Call ~/explore_key_poses; return its answer."""
    from std_srvs.srv import Trigger
    client.wait(lambda: client.node.count_publishers(PROGRESS) > 0, 60.0, 'the explorer')
    return client.call(Trigger, '/pose_explorer/explore_key_poses', timeout_s=timeout_s)
