"""
Every module a node process loads has its .pyc (``make``'s set-up, tools/compile_imports.py).

The environments are installed without compiling all of site-packages; where
PYTHONDONTWRITEBYTECODE is set, a module without a .pyc is compiled again by every
process that imports it.
"""

import os
import subprocess
import sys

import pytest

pytestmark = pytest.mark.environment

NODE_PROCESS = """
import importlib, importlib.util, os, pkgutil, sys
import rclpy
import skin_reflex.nodes
from std_srvs.srv import Trigger
for module in pkgutil.iter_modules(skin_reflex.nodes.__path__, 'skin_reflex.nodes.'):
    importlib.import_module(module.name)
rclpy.init(args=[])
node = rclpy.create_node('bytecode_check')
node.create_service(Trigger, '~/trigger', lambda request, response: response)
node.create_client(Trigger, '~/trigger')
rclpy.spin_once(node, timeout_sec=0.0)
node.destroy_node()
rclpy.shutdown()
for module in list(sys.modules.values()):
    source = getattr(module, '__file__', None)
    if source and source.endswith('.py') and source.startswith(sys.prefix) and \\
            not os.path.exists(importlib.util.cache_from_source(source)):
        print(source)
"""


@pytest.mark.skipif(not os.path.exists(os.path.join(sys.prefix, '.skin_reflex-installed')),
                    reason='an environment not made by the Makefile')
def test_every_module_a_node_process_loads_is_compiled():
    env = {**os.environ, 'PYTHONDONTWRITEBYTECODE': '1'}
    done = subprocess.run([sys.executable, '-c', NODE_PROCESS], env=env, capture_output=True,
                          text=True, timeout=120, check=True)
    missing = done.stdout.split()
    assert not missing, f'{len(missing)} modules without a .pyc: {missing[:20]}'
