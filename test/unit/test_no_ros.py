"""core/ and wire/ need no ROS; this tier runs without it (``make test``: SKIN_REFLEX_NO_ROS)."""

import os
import subprocess
import sys

import pytest

IMPORT_ALL = """
import importlib, pkgutil, sys
sys.path.insert(0, {tests!r})
from conftest import NoRos          # test/unit/conftest.py
sys.meta_path.insert(0, NoRos())
import skin_reflex.core, skin_reflex.wire
for package in (skin_reflex.core, skin_reflex.wire):
    for module in pkgutil.iter_modules(package.__path__, package.__name__ + '.'):
        importlib.import_module(module.name)
print('imported', len(sys.modules))
"""


def test_every_core_and_wire_module_imports_with_ros_unimportable():
    tests = os.path.dirname(os.path.abspath(__file__))
    done = subprocess.run([sys.executable, '-c', IMPORT_ALL.format(tests=tests)],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-3000:]
    assert 'rclpy' not in done.stdout


@pytest.mark.skipif(not os.environ.get('SKIN_REFLEX_NO_ROS'),
                    reason='the tier runs with ROS importable: SKIN_REFLEX_NO_ROS is not set')
def test_rclpy_cannot_be_imported_in_this_tier():
    with pytest.raises(ImportError, match='the unit tier runs without ROS'):
        import rclpy  # noqa: F401
