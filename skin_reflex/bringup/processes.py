"""
Start the nodes as separate processes, the way ``ros2 launch`` starts them.

Each node runs as ``python -m skin_reflex.nodes.<executable> --ros-args -r
__node:=<name> --params-file <shipped> --params-file <this run's overrides>``, as
launch_ros passes them (``skin_reflex.bringup.plan``), its output in a log file, all in
one isolated ROS domain.
"""

import copy
import os
import signal
import subprocess
import sys

from skin_reflex.bringup.plan import COMBINED, node_names, parameter_file, system_nodes
import yaml


def ros_env(domain_id, base=None):
    """Return an environment for an isolated ROS graph on this machine only."""
    env = dict(os.environ if base is None else base)
    env['ROS_DOMAIN_ID'] = str(domain_id)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
    env['PYTHONUNBUFFERED'] = '1'
    return env


def node_command(executable, ros_args=()):
    """Return the command line that runs one node (the console script's module)."""
    return [sys.executable, '-m', f'skin_reflex.nodes.{executable}', '--ros-args',
            *ros_args]


class NodeProcess:
    """One node running in its own process."""

    def __init__(self, executable, params, env, log_dir, use_sim_time=None, name=None,
                 namespace=None, params_file=None):
        self.executable = executable
        self.name = name or executable
        os.makedirs(log_dir, exist_ok=True)
        params = dict(params)
        if use_sim_time is not None:
            params['use_sim_time'] = use_sim_time
        self.params_file = os.path.join(log_dir, f'{self.name}.params.yaml')
        # an executable of several nodes: the same overrides for each (a node takes the
        # ones it declares), and no __node remap, which would give them all one name
        combined = executable in COMBINED
        with open(self.params_file, 'w', encoding='utf-8') as stream:
            # a copy each: one object twice would be a YAML alias, which rcl cannot read
            names = node_names(executable) if combined else (self.name,)
            yaml.safe_dump({f'/**/{name}': {'ros__parameters': copy.deepcopy(params)}
                            for name in names}, stream)
        ros_args = [] if combined else ['-r', f'__node:={self.name}']
        if namespace:
            ros_args += ['-r', f'__ns:={namespace}']
        # the parameter file (default: the shipped one), then the overrides: they win
        ros_args += ['--params-file', params_file or parameter_file(),
                     '--params-file', self.params_file]
        self.log_path = os.path.join(log_dir, f'{self.name}.log')
        self.log = open(self.log_path, 'w', encoding='utf-8')
        self.process = subprocess.Popen(
            node_command(executable, ros_args), env=env, stdout=self.log,
            stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)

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

    def start(self, executable, use_sim_time=None, name=None, params_file=None, **params):
        """
        Start a node (named ``name``, default its executable's); return its NodeProcess.

        ``params_file``: the parameter file before ``params`` (default: the shipped one).
        """
        earlier = self.nodes.get(name or executable)
        if earlier is not None:
            # one of that name still held (a test that failed before it stopped its own):
            # stopped first, or no stop() would ever reach it again and it would outlive us
            earlier.stop()
        node = NodeProcess(executable, params, self.env, self.log_dir, use_sim_time, name,
                           params_file=params_file)
        self.nodes[node.name] = node
        return node

    def check_alive(self):
        """Raise RuntimeError with a node's output when it has died."""
        for node in self.nodes.values():
            if not node.alive():
                raise RuntimeError(f'{node.name} exited with {node.process.returncode}:\n'
                                   + node.output()[-3000:])

    def stop(self):
        for node in reversed(list(self.nodes.values())):
            node.stop()


def start_plan(bringup, plan, extra=None):
    """
    Start what a launch plan says (``bringup.plan.launch_plan``), as the launch file would.

    ``extra``: {executable: {parameter: value}} after the plan's own overrides.
    """
    for executable, (params_file, overrides) in plan:
        bringup.start(executable, params_file=params_file,
                      **{**overrides, **(extra or {}).get(executable, {})})
    return bringup


def start_system(bringup, port, map_file='', urdf=None, key_poses_file='', trace_dir='',
                 mixer=True, initial_positions=None, lockstep=False, reflex_path=True,
                 weight_method=None, excitation=None, scheduling=None, strict_limits=False,
                 sim_params=None):
    """
    Start the whole system (or all but the mixer) in a Bringup; return the Bringup.

    ``reflex_path``: the skin bridge and the mixer in one process, as the launch file
    starts them by default (False: two processes).
    ``scheduling``: (nice, realtime_priority) of every node (None: the defaults, 0 and 0).
    ``strict_limits``: kuka_sim stops the arm at the first command beyond a limit.
    ``sim_params``: more of kuka_sim's parameters (a whole-body skin, say).
    """
    sim = {'skin_port': port, 'lockstep': lockstep, 'strict_limits': strict_limits,
           **(sim_params or {})}
    if urdf:
        sim['urdf'] = urdf
    if initial_positions:
        sim['initial_positions'] = [float(q) for q in initial_positions]
    params = {'kuka_sim': sim, 'skin_bridge': {'listen_port': port},
              'map_server': {'map_file': map_file},
              'pose_explorer': {'key_poses_file': key_poses_file, 'trace_dir': trace_dir}}
    if weight_method:
        params['pose_explorer']['weight_method'] = weight_method
    if excitation:
        params['pose_explorer']['excitation'] = excitation
    params['reflex_path'] = params['skin_bridge']
    everyone = dict(zip(('nice', 'realtime_priority'), scheduling or ()))
    for executable in system_nodes(mixer=mixer, reflex_path=reflex_path):
        bringup.start(executable, **everyone, **params.get(executable, {}))
    return bringup
