"""The package builds with colcon as on a real Jazzy install, and ros2 run finds each node."""

import os
import shutil
import subprocess
import sys

import pytest
from skin_reflex.bringup.plan import COMBINED, NODES
from skin_reflex.bringup.processes import ros_env
from skin_reflex.clients.graph_client import GraphClient
from skin_reflex.ros.parameters.schema import SKIN_PORT_BASE

pytestmark = pytest.mark.sim

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def test_colcon_build_installs_every_executable_where_ros2_run_looks(tmp_path, domain_id):
    colcon = shutil.which('colcon', path=os.path.dirname(sys.executable))
    assert colcon, 'colcon is installed with the test requirements'
    build = subprocess.run(
        [colcon, 'build', '--base-paths', ROOT, '--build-base', str(tmp_path / 'build'),
         '--install-base', str(tmp_path / 'install'), '--packages-select', 'skin_reflex'],
        cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert build.returncode == 0, build.stdout + build.stderr
    prefix = tmp_path / 'install' / 'skin_reflex'
    lib = prefix / 'lib' / 'skin_reflex'
    assert sorted(os.listdir(lib)) == sorted(NODES + tuple(COMBINED))
    share = prefix / 'share'
    assert (share / 'ament_index' / 'resource_index' / 'packages' / 'skin_reflex').exists()
    assert (share / 'skin_reflex' / 'package.xml').exists()
    assert (share / 'skin_reflex' / 'urdf' / 'kuka_lbr_skin.urdf').exists()
    assert (share / 'skin_reflex' / 'config' / 'key_poses.yaml').exists()

    # what sourcing install/setup.bash and `ros2 run skin_reflex <node>` amount to
    env = ros_env(domain_id)
    site = next((prefix / 'lib').glob('python3*/site-packages'))
    env['PYTHONPATH'] = os.pathsep.join([str(site), env.get('PYTHONPATH', '')])
    env['AMENT_PREFIX_PATH'] = str(prefix)
    # each domain's default skin port (bringup.domains hands out none that DDS takes)
    run_installed(lib, env, tmp_path, NODES, NODES, SKIN_PORT_BASE + domain_id)
    # the launch file's default: the bridge and the mixer in one process (in a domain
    # of its own: the nodes of the same names that just ended are not seen there)
    from skin_reflex.bringup.domains import next_domain_id
    for executable, names in COMBINED.items():
        domain = next_domain_id()
        run_installed(lib, dict(env, ROS_DOMAIN_ID=str(domain)), tmp_path, [executable],
                      names, SKIN_PORT_BASE + domain)
    # the installed kuka_sim found the installed URDF through the ament index
    installed_urdf = share / 'skin_reflex' / 'urdf' / 'kuka_lbr_skin.urdf'
    assert f'from {installed_urdf}' in (tmp_path / 'kuka_sim.log').read_text()


def run_installed(lib, env, tmp_path, executables, node_names, port):
    """Run installed executables until the graph shows node_names; then end them."""
    logs = {n: open(tmp_path / f'{n}.log', 'w') for n in executables}
    arguments = {'kuka_sim': ['-p', f'skin_port:={port}'],
                 'skin_bridge': ['-p', f'listen_port:={port}'],
                 'reflex_path': ['-p', f'listen_port:={port}']}
    processes = [subprocess.Popen([str(lib / n), '--ros-args', *arguments.get(n, [])],
                                  env=env, stdout=logs[n], stderr=subprocess.STDOUT,
                                  cwd=tmp_path) for n in executables]
    client = GraphClient(env_domain_id=int(env['ROS_DOMAIN_ID']))
    try:
        try:
            # in the graph, and done starting: kuka_sim says where its URDF came from last
            client.wait(lambda: set(node_names) <= set(client.node.get_node_names()) and (
                'kuka_sim' not in executables
                or 'skin datagrams to' in (tmp_path / 'kuka_sim.log').read_text()), 60.0,
                f'the nodes {list(node_names)} in the graph')
        except TimeoutError as err:
            raise AssertionError(f'{err}: {client.node.get_node_names()}\n' + '\n'.join(
                (tmp_path / f'{n}.log').read_text()[-2000:] for n in executables)) from None
        assert all(p.poll() is None for p in processes)
    finally:
        client.close()
        for p in processes:
            p.terminate()
            p.wait(10)
        for log in logs.values():
            log.close()
