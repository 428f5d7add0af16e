"""
The robot of the mixer's node tests: five joints far from their bounds.

``ARM`` are the mixer's parameters for it: ``test/data/urdf/test_chain.urdf`` (joints
j1, j2, r1, r2, r3, bounds +-10 rad) and an acceleration limit that makes every ramp one
step, so that a command is eqs. 7-8's at once. The ramps and the bounds have tests of
their own (test/unit/test_mixer.py, test/system/test_real_arm.py).
"""

import pathlib
import threading

from sensor_msgs.msg import JointState
from skin_reflex.ros import messages

CHAIN_URDF = str(pathlib.Path(__file__).parent.parent / 'data' / 'urdf' / 'test_chain.urdf')
CHAIN_JOINTS = ('j1', 'j2', 'r1', 'r2', 'r3')
# (joint states that a busy test process sends late are no stale arm here)
ARM = {'robot_urdf': CHAIN_URDF, 'acceleration_limits_rad_s2': [1e6],
       'joint_state_timeout_s': 5.0}


def publish_joint_states(client, ns=''):
    """
    Stand in for the arm's /joint_states (in ns), at 200 Hz, from a thread of its own.

    Not a timer of the client's: its executor, busy with the commands of a moving mixer
    and the timers of earlier tests, left a timer's joint states seconds late. Return an
    Event: set it before a test of the same client needs the sim's /joint_states.
    """
    pub = client.node.create_publisher(JointState, f'{ns}/{messages.JOINT_STATES}',
                                       messages.RELIABLE)
    zeros = [0.0] * len(CHAIN_JOINTS)
    state = JointState(name=list(CHAIN_JOINTS), position=zeros, velocity=zeros, effort=zeros)
    stop = threading.Event()

    def run():
        while not stop.wait(0.005) and client.node.context.ok():
            try:
                pub.publish(state)
            except Exception:  # noqa: B902  the client is closing
                return
    threading.Thread(target=run, daemon=True).start()
    return stop
