#!/usr/bin/env python3
"""
Byte-compile the modules that the package and its test tiers import (``make``'s set-up).

The environments are installed with ``pip install --no-compile``: compiling the whole
of site-packages costs more CPU than the rest of the install, and the processes load a
fraction of it. Where PYTHONDONTWRITEBYTECODE is set, Python writes no ``.pyc`` files
itself, and every node process would compile those modules again as it imports them.
This script imports what they import, with the writing of ``.pyc`` files switched on:
every module of skin_reflex, the libraries that it imports inside functions, the test
tiers' tools and the plugins those load through entry points.

    python tools/compile_imports.py [--no-ros]

``--no-ros``: the environment has no ROS (the unit tier's Noble environment).
"""

import sys

sys.dont_write_bytecode = False     # before any import below: each one writes its .pyc

import argparse  # noqa: E402,I100,I202
import importlib  # noqa: E402
import importlib.metadata  # noqa: E402
import importlib.util  # noqa: E402
import os  # noqa: E402
import pkgutil  # noqa: E402
import py_compile  # noqa: E402

# imported inside functions by skin_reflex, so not loaded by importing its modules
LAZY = ('scipy.spatial', 'scipy.optimize', 'sqlite3', 'rosbags.rosbag2', 'rosbags.highlevel',
        'rosbags.typesys', 'matplotlib.figure', 'matplotlib.backends.backend_agg')
ROS_LAZY = ('rclpy.serialization', 'rclpy.executors', 'rcl_interfaces.srv',
            'diagnostic_msgs.msg', 'ament_index_python.packages')
TOOLS = ('pytest_timeout', 'execnet', 'flake8.main.cli', 'ament_flake8.main',
         'ament_pep257.main')
WALKED = ('skin_reflex', '_pytest', 'xdist')      # every module of these
# the plugins the test tiers' tools load by entry point: pytest's, flake8's, colcon's
ENTRY_POINT_GROUPS = ('pytest11', 'flake8.extension', 'flake8.report')
ENTRY_POINT_PREFIXES = ('colcon_core.',)


def try_import(name):
    try:
        importlib.import_module(name)
    except Exception:  # noqa: B902  absent from this environment, or failing to load alone
        pass


def exercise_ros():
    """Make a node with a service, a client and a topic: what rclpy loads only then."""
    # a node of this process alone: nobody's ROS graph on the machine sees it
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'OFF'
    import rclpy
    from std_msgs.msg import String
    from std_srvs.srv import Trigger
    rclpy.init(args=[])
    try:
        node = rclpy.create_node('compile_imports')
        node.create_service(Trigger, '~/trigger', lambda request, response: response)
        node.create_client(Trigger, '~/trigger')
        node.create_subscription(String, '~/text', lambda msg: None, 1)
        node.create_publisher(String, '~/text', 1).publish(String(data='x'))
        rclpy.spin_once(node, timeout_sec=0.0)
        node.destroy_node()
    finally:
        rclpy.shutdown()


def compile_the_rest():
    """Compile the modules loaded before this script ran (by .pth files) that have none."""
    for module in list(sys.modules.values()):
        source = getattr(module, '__file__', None)
        if source and source.endswith('.py') and \
                not os.path.exists(importlib.util.cache_from_source(source)):
            try:
                py_compile.compile(source, doraise=True)
            except (py_compile.PyCompileError, OSError) as err:
                print(f'not compiled: {source}: {err}', file=sys.stderr)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--no-ros', dest='ros', action='store_false')
    args = parser.parse_args()
    os.environ.setdefault('MPLBACKEND', 'Agg')
    if not args.ros:
        os.environ['SKIN_REFLEX_NO_ROS'] = '1'
    for package in WALKED:
        try:
            path = importlib.import_module(package).__path__
        except ImportError:
            continue        # not in this environment
        for module in pkgutil.walk_packages(path, f'{package}.'):
            if args.ros or not module.name.startswith(('skin_reflex.nodes',
                                                       'skin_reflex.ros')):
                try_import(module.name)
    for name in LAZY + TOOLS + (ROS_LAZY if args.ros else ()):
        try_import(name)
    entry_points = importlib.metadata.entry_points()
    for group in entry_points.groups:
        if group in ENTRY_POINT_GROUPS or group.startswith(ENTRY_POINT_PREFIXES):
            for entry in entry_points.select(group=group):
                try_import(entry.module)
    if args.ros:
        exercise_ros()
    compile_the_rest()
    print(f'{len(sys.modules)} modules loaded, each with its .pyc')


if __name__ == '__main__':
    main()
