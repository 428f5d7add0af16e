"""
Start the nodes as separate processes, the way a launch file would.

ros2 launch is not on PyPI: each node runs as its own
``python -m skin_reflex.nodes.<name>`` with a parameter file, its output in a log file,
all in one isolated ROS domain.
"""

import os
import signal
import subprocess
import sys
import time

import yaml

NODES = ('kuka_sim', 'skin_bridge', 'map_server', 'pose_explorer', 'reflex_mixer')


def ros_env(domain_id, base=None):
    """Return an environment for an isolated ROS graph on this machine only."""
    env = dict(os.environ if base is None else base)
    env['ROS_DOMAIN_ID'] = str(domain_id)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
    env['PYTHONUNBUFFERED'] = '1'
    return env


class NodeProcess:
    """One node running in its own process."""

    def __init__(self, name, params, env, log_dir, use_sim_time=True):
        self.name = name
        os.makedirs(log_dir, exist_ok=True)
        params = dict(params)
        if use_sim_time and name != 'kuka_sim':
            params.setdefault('use_sim_time', True)
        self.params_file = os.path.join(log_dir, f'{name}.params.yaml')
        with open(self.params_file, 'w', encoding='utf-8') as stream:
            yaml.safe_dump({name: {'ros__parameters': params}}, stream)
        self.log_path = os.path.join(log_dir, f'{name}.log')
        self.log = open(self.log_path, 'w', encoding='utf-8')
        self.process = subprocess.Popen(
            [sys.executable, '-m', f'skin_reflex.nodes.{name}', '--ros-args',
             '--params-file', self.params_file],
            env=env, stdout=self.log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)

    def alive(self):
        return self.process.poll() is None

    def stop(self, timeout_s=5.0):
        """Stop the node with SIGINT (a clean shutdown), then SIGKILL; return its exit code."""
        if self.alive():
            self.process.send_signal(signal.SIGINT)
            try:
                self.process.wait(timeout_s)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        self.log.close()
        return self.process.returncode

    def output(self):
        with open(self.log_path, encoding='utf-8', errors='replace') as stream:
            return stream.read()


class Bringup:
    """A set of node processes sharing one ROS domain."""

    def __init__(self, domain_id, log_dir):
        self.env = ros_env(domain_id)
        self.log_dir = log_dir
        self.nodes = {}

    def start(self, name, **params):
        self.nodes[name] = NodeProcess(name, params, self.env, self.log_dir)
        return self.nodes[name]

    def check_alive(self):
        """Raise RuntimeError with a node's output when it has died."""
        for node in self.nodes.values():
            if not node.alive():
                raise RuntimeError(f'{node.name} exited with {node.process.returncode}:\n'
                                   + node.output()[-3000:])

    def stop(self):
        for node in reversed(list(self.nodes.values())):
            node.stop()


def start_system(bringup, port, map_file='', urdf=None, key_poses_file='', trace_dir='',
                 mixer=True, initial_positions=None):
    """Start the whole system (or all but the mixer) in a Bringup; return the Bringup."""
    sim = {'skin_port': port}
    if urdf:
        sim['urdf'] = urdf
    if initial_positions:
        sim['initial_positions'] = [float(q) for q in initial_positions]
    bringup.start('kuka_sim', **sim)
    bringup.start('skin_bridge', listen_port=port)
    bringup.start('map_server', map_file=map_file)
    if mixer:
        bringup.start('reflex_mixer')
    bringup.start('pose_explorer', key_poses_file=key_poses_file, trace_dir=trace_dir)
    return bringup


def wait_until(condition, timeout_s, spin=None, what='condition'):
    """Call spin() until condition() is true; raise TimeoutError after timeout_s."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if condition():
            return
        if spin is not None:
            spin()
        else:
            time.sleep(0.01)
    if condition():
        return
    raise TimeoutError(f'timed out after {timeout_s:g} s waiting for {what}')
