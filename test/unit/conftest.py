"""
The unit tier: core/, wire/ and sim/ without ROS.

With ``SKIN_REFLEX_NO_ROS=1`` (``make test`` sets it for this tier) no ROS Python package
can be imported in this session at all: a unit test that needs rclpy, a message type or
rosidl fails at once.
"""

import importlib.abc
import os
import sys

ROS_PACKAGES = {'rclpy', 'rcl_interfaces', 'rosidl_runtime_py', 'rosidl_parser',
                'builtin_interfaces', 'std_msgs', 'sensor_msgs', 'std_srvs', 'rosgraph_msgs',
                'diagnostic_msgs', 'geometry_msgs', 'visualization_msgs', 'ament_index_python'}


class NoRos(importlib.abc.MetaPathFinder):
    """Refuses every ROS package."""

    def find_spec(self, name, path=None, target=None):
        if name.partition('.')[0] in ROS_PACKAGES:
            raise ImportError(f'{name}: the unit tier runs without ROS (SKIN_REFLEX_NO_ROS)')
        return None


if os.environ.get('SKIN_REFLEX_NO_ROS'):
    sys.meta_path.insert(0, NoRos())
