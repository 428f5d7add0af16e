"""
The package as a ROS 2 user drives it: ros2 run, the README's commands, launch's arguments.

There is no ros2 CLI on PyPI, so each command is sent with rclpy as the CLI sends it
(``Ros2Cli``): the same services, the same message filling from YAML, the same
parameter value parsing. The nodes are the real processes, over real DDS.
"""

import os
import re
import shlex
import signal
import subprocess
import time

import numpy as np
import pytest
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.srv import GetParameters, ListParameters, SetParameters
from rclpy.parameter import Parameter, parameter_value_to_python
from sensor_msgs.msg import JointState
from skin_reflex.bringup import plan, processes as bringup
from skin_reflex.clients.graph_client import GraphClient
from skin_reflex.ros import messages
from skin_reflex.ros.messages import datagram_counters
from skin_reflex.ros.parameters.documents import markdown_text, parameter_file_text
from skin_reflex.ros.parameters.schema import SHARED
from skin_reflex.ros.parameters.tables import TABLES
from std_msgs.msg import String
import yaml

pytestmark = pytest.mark.sim

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def readme_ros_commands():
    """Return every ros2 command line of the README's code blocks, in order."""
    with open(os.path.join(ROOT, 'README.md'), encoding='utf-8') as stream:
        text = stream.read()
    # the plain blocks: a ```shell block is another robot's (test_own_robot.py)
    blocks = [body for language, body in re.findall(r'^```(\w*)\n(.*?)^```', text, re.S | re.M)
              if not language]
    commands = []
    for block in blocks:
        for line in block.splitlines():
            line = line.split('  #', 1)[0].strip()
            if line.startswith('ros2 '):
                commands.append(line)
    return commands


def interface(type_name):
    """Return the class of 'pkg/srv/Name' or 'pkg/msg/Name'."""
    package, kind, name = type_name.split('/')
    return getattr(__import__(f'{package}.{kind}', fromlist=[name]), name)


def fill(message, values):
    """Set a message's fields from a YAML mapping, as rosidl_runtime_py.set_message_fields."""
    for key, value in (values or {}).items():
        current = getattr(message, key)
        if isinstance(value, dict):
            fill(current, value)
        else:
            setattr(message, key, value)
    return message


def parameter_value(text):
    """Return a ParameterValue of the CLI's text, as ros2param's get_parameter_value."""
    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError:
        value = text
    if value is None or isinstance(value, dict):
        value = text
    return Parameter('p', value=value).get_parameter_value()


class Ros2Cli:
    """The ros2 verbs the README uses, over rclpy (what ros2cli does under the hood)."""

    def __init__(self, client, env, log_dir):
        self.client, self.env, self.log_dir = client, env, log_dir
        self.processes = {}

    def __call__(self, line):
        argv = shlex.split(line)
        assert argv[0] == 'ros2', line
        verb = argv[1:3]
        if verb[0] == 'run':
            return self.run(argv[2], argv[3], argv[4:])
        if verb[0] == 'launch':
            # no launch on PyPI: the launch file starts launch_plan()'s nodes, which the
            # tests below start with the arguments launch_ros passes
            path = os.path.join(ROOT, 'launch', argv[3])
            with open(path, encoding='utf-8') as stream:
                assert 'launch_plan(' in stream.read(), path
            return None
        if verb == ['service', 'call']:
            srv = interface(argv[4])
            request = fill(srv.Request(), yaml.safe_load(argv[5]) if len(argv) > 5 else None)
            # ros2 service call waits as long as it takes (an exploration on a busy
            # machine runs the sim slower than real time)
            return self.client.call(srv, argv[3], request, timeout_s=600.0)
        if verb == ['topic', 'pub']:
            assert '--once' in argv, line
            name, msg_type, values = [a for a in argv[3:] if a != '--once']
            publisher = self.client.node.create_publisher(interface(msg_type), name, 10)
            # --once waits for one matching subscription, as ros2 topic pub does
            self.client.wait(lambda: publisher.get_subscription_count() > 0, 30.0,
                             f'a subscriber of {name}')
            publisher.publish(fill(interface(msg_type)(), yaml.safe_load(values)))
            self.client.spin_for(0.2)
            return None
        if verb == ['topic', 'echo']:
            assert '--once' in argv, line
            name = [a for a in argv[3:] if a != '--once'][0]
            # ros2 topic echo takes a latched publisher's QoS (transient local) from it
            with self.client.subscribed(String, name, messages.LATCHED):
                return self.client.wait_for_message(name, 30.0, after=0)
        if verb == ['param', 'set']:
            node, name, text = argv[3:6]
            request = SetParameters.Request(parameters=[
                ParameterMsg(name=name, value=parameter_value(text))])
            return self.client.call(SetParameters, f'{node}/set_parameters', request).results[0]
        if verb == ['param', 'get']:
            node, name = argv[3:5]
            return self.get(node, [name])[name]
        if verb == ['param', 'dump']:
            return self.dump(argv[3])
        if verb == ['param', 'list']:
            return {node: self.list(node) for node in self.visible_nodes()}
        raise AssertionError(f'the test does not know how to send: {line}')

    def run(self, package, executable, ros_args):
        assert package == 'skin_reflex'
        log = open(os.path.join(self.log_dir, f'{executable}.log'), 'w', encoding='utf-8')
        command = bringup.node_command(executable, ros_args[1:] if ros_args else ())
        self.processes[executable] = (subprocess.Popen(
            command, env=self.env, stdout=log, stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL), log)
        return self.processes[executable][0]

    def output(self, executable):
        with open(os.path.join(self.log_dir, f'{executable}.log'), encoding='utf-8') as f:
            return f.read()

    def visible_nodes(self):
        """Return the nodes ros2cli lists (hidden ones, with a leading underscore, are not)."""
        return sorted((ns.rstrip('/') + '/' + name) for name, ns in
                      self.client.node.get_node_names_and_namespaces()
                      if not name.startswith('_') and name != self.client.node.get_name())

    def list(self, node):  # noqa: A003  ros2 param list
        return list(self.client.call(ListParameters, f'{node}/list_parameters',
                                     timeout_s=10.0).result.names)

    def get(self, node, names):
        values = self.client.call(GetParameters, f'{node}/get_parameters',
                                  GetParameters.Request(names=list(names))).values
        assert len(values) == len(names), f'{node} answered {len(values)} of {len(names)}'
        return {n: parameter_value_to_python(v) for n, v in zip(names, values)}

    def dump(self, node):
        """Return every parameter of a node, as ros2 param dump gets them."""
        return self.get(node, self.list(node))

    def stop_all(self):
        codes = {}
        for executable, (process, log) in self.processes.items():
            if process.poll() is None:
                process.send_signal(signal.SIGINT)
            try:
                codes[executable] = process.wait(10.0)
            except subprocess.TimeoutExpired:
                process.kill()
                codes[executable] = process.wait()
            log.close()
        return codes


# what rclpy declares on every node of its own
RCLPY_PARAMETERS = {'use_sim_time', 'start_type_description_service'}


def table_names(executable):
    """Return every parameter name a node declares: its table's and rclpy's own."""
    return {row.name for row in TABLES[executable]} | RCLPY_PARAMETERS


def test_the_shipped_parameter_file_is_what_the_nodes_declare():
    with open(os.path.join(ROOT, 'config', 'skin_reflex.yaml'), encoding='utf-8') as stream:
        shipped = stream.read()
    assert shipped == parameter_file_text(), \
        'config/skin_reflex.yaml is out of date: python -m skin_reflex params > it'
    data = yaml.safe_load(shipped)
    for executable in plan.NODES:
        names = set()
        stack = [('', data[f'/**/{executable}']['ros__parameters'])]
        while stack:
            prefix, values = stack.pop()
            for key, value in values.items():
                if isinstance(value, dict):
                    stack.append((f'{prefix}{key}.', value))
                else:
                    names.add(prefix + key)
        # use_sim_time: under /** for all, and kuka_sim's own false; joint_name_map
        # under /** for the nodes that declare it
        shared = {row.name for row in SHARED if row in TABLES[executable]}
        assert names | shared | RCLPY_PARAMETERS == table_names(executable), executable
    assert set(data['/**']['ros__parameters']) == {'use_sim_time'} | {r.name for r in SHARED}


def test_the_parameters_doc_is_what_the_nodes_declare():
    with open(os.path.join(ROOT, 'doc', 'parameters.md'), encoding='utf-8') as stream:
        doc = stream.read()
    assert doc == markdown_text(), \
        'doc/parameters.md is out of date: python -m skin_reflex params --markdown > it'


def test_a_p_that_the_parameter_file_shadows_is_said_at_start(tmp_path):
    """
    Issue #20: a file's entry for a node wins over -p, which counts for every node.

    ``--params-file <the shipped file> -p listen_port:=45041`` listened on the file's port,
    and nothing said so.
    """
    from skin_reflex.bringup.domains import next_domain_id
    shipped = os.path.join(ROOT, 'config', 'skin_reflex.yaml')
    log = tmp_path / 'skin_bridge.log'
    with open(log, 'w', encoding='utf-8') as stream:
        process = subprocess.Popen(
            bringup.node_command('skin_bridge', [
                '--params-file', shipped, '-p', 'listen_port:=45041', '-p',
                'use_sim_time:=false']),
            env=bringup.ros_env(next_domain_id()), stdout=stream, stderr=subprocess.STDOUT)
        try:
            deadline = time.monotonic() + 60.0
            while 'is shadowed by' not in log.read_text():
                assert time.monotonic() < deadline and process.poll() is None, log.read_text()
                time.sleep(0.05)
        finally:
            process.send_signal(signal.SIGINT)
            process.wait(20.0)
    output = log.read_text()
    assert ('-p listen_port:=45041 is shadowed by the entry /**/skin_bridge of '
            f'{shipped}') in output, output
    assert 'listen_port is 0, not 45041' in output and \
        '-p skin_bridge:listen_port:=45041 after --params-file' in output, output
    # the -p that no entry names is not shadowed: use_sim_time is false
    assert 'use_sim_time:=false is shadowed' not in output


@pytest.fixture(scope='module')
def readme_system(domain_id, tmp_path_factory):
    """Yield a Ros2Cli that runs the README's commands: plain ros2 run, no parameter file."""
    log_dir = str(tmp_path_factory.mktemp('readme'))
    env = bringup.ros_env(domain_id)
    client = GraphClient('readme_user', env_domain_id=domain_id)
    cli = Ros2Cli(client, env, log_dir)
    try:
        yield cli
    finally:
        cli.stop_all()
        client.close()


def test_every_ros2_command_of_the_readme_does_what_it_says(readme_system):
    cli = readme_system
    client = cli.client
    commands = readme_ros_commands()
    assert [c for c in commands if c.startswith('ros2 run')] == [
        f'ros2 run skin_reflex {n}' for n in plan.NODES], commands
    for line in commands:
        result = cli(line)
        if line.startswith(('ros2 run', 'ros2 launch')):
            continue
        if ' service call ' in line:
            assert result.success, (line, result.message)
        elif ' param set ' in line:
            assert result.successful, (line, result.reason)
        elif line.startswith('ros2 param get /map_server map_file'):
            # the default map, in the per-user place of ROS_HOME (the test's own)
            assert result == os.path.join(os.environ['ROS_HOME'], 'skin_reflex', 'map.yaml')
        elif line.startswith('ros2 param get /pose_explorer key_poses_file'):
            assert result.endswith(os.path.join('config', 'key_poses.yaml'))
            assert os.path.exists(result)
        elif ' param dump ' in line:
            node = line.split()[3].lstrip('/')
            assert set(result) == table_names(node), line
        elif line == 'ros2 param list':
            assert set(result) == {f'/{n}' for n in plan.NODES}, result
        elif ' topic pub ' in line and '/kuka_sim/touch' in line:
            assert_the_arm_moves(client)
        elif ' topic echo ' in line and '/kuka_sim/touch_result' in line:
            assert yaml.safe_load(result.data)['accepted'], result.data
        for executable, (process, _) in cli.processes.items():
            assert process.poll() is None, cli.output(executable)
    # ros2 run alone runs every node on kuka_sim's clock, and the map was saved
    for executable in plan.NODES:
        sim_time = cli.get(f'/{executable}', ['use_sim_time'])['use_sim_time']
        assert sim_time == (executable != 'kuka_sim'), executable
    assert os.path.exists(os.path.join(os.environ['ROS_HOME'], 'skin_reflex', 'map.yaml'))


def wait_for_nodes(client, names, timeout_s=60.0):
    client.wait(lambda: set(names) <= {n for n, _ in
                                       client.node.get_node_names_and_namespaces()},
                timeout_s, f'the nodes {sorted(names)}')


def sim_positions(client):
    msg = client.wait_for_message(messages.JOINT_STATES, 10.0)
    return messages.stamp_to_s(msg.header.stamp), np.array(msg.position)


def assert_the_arm_moves(client, within_s=2.0, at_least_rad=0.01):
    """Assert that the arm moves by at_least_rad (norm over joints) within within_s, sim time."""
    with client.subscribed(JointState, messages.JOINT_STATES, messages.RELIABLE):
        t0, q0 = sim_positions(client)
        moved = 0.0
        deadline = time.monotonic() + 60.0
        t = t0
        while t - t0 < within_s and time.monotonic() < deadline:
            t, q = sim_positions(client)
            moved = max(moved, float(np.linalg.norm(q - q0)))
    assert moved >= at_least_rad, f'the arm moved {moved:.4f} rad in {t - t0:.2f} s'


# --- as launch_ros starts them: other names, a namespace, the parameter file -----------

OTHER_NAMES = {'kuka_sim': 'arm_sim', 'skin_bridge': 'skin', 'map_server': 'smmap',
               'reflex_mixer': 'mixer', 'pose_explorer': 'explorer'}
# renamed, the nodes are told each other's names: the explorer its mixer's, the mixer its
# map server's, the map server its explorer's (each takes what it is sent from those only)
CHANGED = {'kuka_sim': {'command_timeout_s': 0.2}, 'skin_bridge': {'freeze_samples': 400},
           'map_server': {'select_period_s': 0.2, 'explorer_node': 'explorer'},
           'reflex_mixer': {'max_velocity_rad_s': 0.3, 'map_server_node': 'smmap'},
           'pose_explorer': {'amplitude_rad_s': 0.3, 'mixer_node': 'mixer'}}
NAMESPACE = '/robot1'


def renamed_parameter_file(path, shipped):
    """Write the shipped file with each node's section under its new name, some values changed."""
    with open(shipped, encoding='utf-8') as stream:
        data = yaml.safe_load(stream)
    for executable, name in OTHER_NAMES.items():
        section = data.pop(f'/**/{executable}')
        section['ros__parameters'].update(CHANGED[executable])
        data[f'/**/{name}'] = section
    with open(path, 'w', encoding='utf-8') as stream:
        yaml.safe_dump(data, stream)
    return str(path)


@pytest.fixture(scope='module')
def launched(tmp_path_factory):
    """Yield the launch file's nodes, started with the arguments launch_ros passes them."""
    from skin_reflex.bringup.domains import next_domain_id
    domain = next_domain_id()
    tmp = tmp_path_factory.mktemp('launched')
    env = bringup.ros_env(domain)
    client = GraphClient('launch_user', env_domain_id=domain)
    processes = {}
    for executable, (shipped, overrides) in plan.launch_plan():
        nodes = plan.node_names(executable)
        name = '_'.join(OTHER_NAMES[node] for node in nodes)
        # launch_ros writes a dict of parameters into a file of its own, under /**
        override_file = tmp / f'{name}.overrides.yaml'
        override_file.write_text(yaml.safe_dump({'/**': {'ros__parameters': overrides}}))
        # launch's name= (a process-wide __node:=) for a process of one node; in one of
        # several (reflex_path), a rename of each node by its name
        renames = ['-r', f'__node:={name}'] if len(nodes) == 1 else [
            arg for node in nodes for arg in ('-r', f'{node}:__node:={OTHER_NAMES[node]}')]
        ros_args = [*renames, '-r', f'__ns:={NAMESPACE}', '--params-file',
                    renamed_parameter_file(tmp / f'{name}.yaml', shipped),
                    '--params-file', str(override_file)]
        log = open(tmp / f'{name}.log', 'w', encoding='utf-8')
        processes[executable] = (subprocess.Popen(
            bringup.node_command(executable, ros_args), env=env, stdout=log,
            stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL), tmp / f'{name}.log', log)
    try:
        wait_for_nodes(client, set(OTHER_NAMES.values()))
        yield client, processes
    finally:
        for process, _, log in processes.values():
            if process.poll() is None:
                process.kill()
                process.wait()
            log.close()
        client.close()


def test_launched_nodes_have_one_name_each_and_the_files_parameters(launched):
    client, processes = launched
    # by default the bridge and the mixer share a process (reflex_path), renamed each
    assert sorted(processes) == ['kuka_sim', 'map_server', 'pose_explorer', 'reflex_path']
    cli = Ros2Cli(client, None, None)
    graph = client.node.get_node_names_and_namespaces()
    for executable, name in OTHER_NAMES.items():
        assert graph.count((name, NAMESPACE)) == 1, graph
        assert not any(n == executable for n, _ in graph), graph
    assert cli.visible_nodes() == sorted(f'{NAMESPACE}/{n}' for n in OTHER_NAMES.values())
    for executable, name in OTHER_NAMES.items():
        dumped = cli.dump(f'{NAMESPACE}/{name}')
        assert set(dumped) == table_names(executable), name
        for key, value in CHANGED[executable].items():
            assert dumped[key] == value, (name, key)
        assert dumped['use_sim_time'] == (executable != 'kuka_sim'), name
    # relative topics follow the namespace; /clock stays where rclpy's time source looks
    topics = dict(client.node.get_topic_names_and_types())
    for topic in ('joint_states', 'skin/proximity', 'velocity_controller/commands',
                  'sensory_motor_map/active_tile'):
        assert f'{NAMESPACE}/{topic}' in topics, sorted(topics)
    assert '/clock' in topics and '/joint_states' not in topics
    # the explorer found its mixer in the namespace; the whole system is alive
    client.wait(lambda: client.node.count_publishers(
        f'{NAMESPACE}/skin/proximity') == 1, 30.0, 'the bridge in the namespace')
    for process, log_path, _ in processes.values():
        assert process.poll() is None, log_path.read_text()


def test_the_launched_default_explores_and_reacts_to_a_touch(launched):
    # the bridge and the mixer in one process, renamed each: the explorer quiets the
    # mixer it is told of, the tile reaches it, and a touch of the sim gives commands
    from skin_reflex.wire.touch import touch_yaml
    from std_msgs.msg import Float64MultiArray, String
    from std_srvs.srv import Trigger
    client, _ = launched
    answer = client.call(Trigger, f'{NAMESPACE}/explorer/explore', timeout_s=400.0)
    assert answer.success, answer.message
    commands = []
    client.subscribe(Float64MultiArray, f'{NAMESPACE}/velocity_controller/commands',
                     messages.RELIABLE, on_message=lambda msg: commands.append(msg.data))
    touch = client.node.create_publisher(String, f'{NAMESPACE}/arm_sim/touch', 10)
    client.wait(lambda: touch.get_subscription_count() > 0, 30.0, 'the sim')
    touch.publish(String(data=touch_yaml([11], distance_mm=1.0, duration_s=1.0)))
    client.wait(lambda: any(np.any(c) for c in commands), 60.0, 'a command for the touch')
    moving = [np.array(c) for c in commands if np.any(c)]
    # within the renamed mixer's limit from the launch's parameter file
    assert max(np.abs(c).max() for c in moving) <= CHANGED['reflex_mixer'][
        'max_velocity_rad_s'] + 1e-9


def test_two_sigints_at_once_end_every_node_cleanly(launched):
    client, processes = launched
    for process, _, _ in processes.values():
        process.send_signal(signal.SIGINT)
        process.send_signal(signal.SIGINT)   # the terminal's and launch's, together
    for executable, (process, log_path, log) in processes.items():
        code = process.wait(20.0)
        log.flush()
        output = log_path.read_text()
        assert code == 0, (executable, code, output[-3000:])
        assert 'Traceback' not in output and 'process has died' not in output, output[-3000:]


# --- two systems on one machine ------------------------------------------------------------

def bridge_counters(client):
    # the bridge's message (the map server's skin model says its state there too)
    deadline = time.monotonic() + 10.0
    while True:
        counters = datagram_counters(client.wait_for_message(messages.DIAGNOSTICS, 10.0))
        if 'skin_bridge' in counters or time.monotonic() > deadline:
            return counters['skin_bridge']


def test_two_systems_in_two_domains_stay_apart(tmp_path):
    """Default ports differ by domain; a sim sent to the wrong port is refused by sender."""
    from skin_reflex.bringup.domains import next_domain_id
    from diagnostic_msgs.msg import DiagnosticArray
    domains = [next_domain_id(), next_domain_id()]
    systems, clients = [], []
    try:
        for domain in domains:
            system = bringup.Bringup(domain, str(tmp_path / f'domain_{domain}'))
            for executable in ('kuka_sim', 'skin_bridge', 'map_server', 'reflex_mixer'):
                system.start(executable)    # every port and file by default
            systems.append(system)
            client = GraphClient(f'domain_{domain}_user', env_domain_id=domain)
            client.subscribe(DiagnosticArray, messages.DIAGNOSTICS)
            clients.append(client)
        for client in clients:
            # ten processes start at once: the first /diagnostics may take more than the
            # 10 s bridge_counters waits for the next one
            client.wait(lambda c=client: messages.DIAGNOSTICS in c.latest, 60.0,
                        'the first /diagnostics')
            client.wait(lambda c=client: bridge_counters(c)['frames'] > 1000, 60.0,
                        'a second of frames')
        first = [bridge_counters(c) for c in clients]
        # a third sim, in the second domain, sends into the first domain's port
        systems[1].nodes['stray'] = bringup.NodeProcess(
            'kuka_sim', {'skin_port': 47800 + domains[0]}, systems[1].env,
            str(tmp_path / 'stray'), name='stray_sim')
        clients[0].wait(lambda: bridge_counters(clients[0])['foreign_sender'] > 1000, 60.0,
                        'the stray datagrams refused')
        last = [bridge_counters(c) for c in clients]
        for before, after in zip(first, last):
            assert after['out_of_order'] == before['out_of_order'] == 0, after
            assert after['unknown_unit'] == 0 and after['frames'] > before['frames'], after
        # the second bridge's log names whoever sent it foreign datagrams (one CI run: 4)
        assert last[1]['foreign_sender'] == 0, (domains, last[1], [
            line for line in systems[1].nodes['skin_bridge'].output().splitlines()
            if 'dropped' in line or 'skin datagrams from' in line])
        for system in systems:
            system.check_alive()
    finally:
        for client in clients:
            client.close()
        for system in systems:
            system.stop()
