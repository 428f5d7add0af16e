"""
A Ctrl-C before a node's ``main`` runs: noted, and the node ends at once with exit code 0.

An executable imports numpy, rclpy and the rest for most of a second before
``node_main.run`` installs its handlers; a SIGINT then (``ros2 launch`` stopped right
after it started) raised a KeyboardInterrupt inside an import: a traceback and exit
code -2. The executables (``scripts/skin_reflex_node``) note a signal from their first
line and ``adopt`` what they noted; ``skin_reflex.nodes`` installs ``note`` first thing,
in a node's process only (``python -m skin_reflex.nodes.<executable>`` too), and ``run``
ends the node cleanly if a signal came. Nothing here imports more than ``signal``.
"""

import os
import signal
import sys

EXECUTABLES = ('kuka_sim', 'skin_bridge', 'map_server', 'reflex_mixer', 'pose_explorer',
               'reflex_path')
_came = []


def _note(signum, frame):
    _came.append(signum)


def in_executable(argv=None):
    """
    Return True when this process runs a node's executable.

    ``ros2 run`` runs the console script (argv[0] is its path); ``python -m
    skin_reflex.nodes.<executable>`` is being located while argv[0] is still '-m'. A
    program that imports a node (a test, the demo) keeps its own handlers.
    """
    argv = sys.argv if argv is None else argv
    return bool(argv) and (argv[0] == '-m' or os.path.basename(argv[0]) in EXECUTABLES)


def install():
    """Note SIGINT and SIGTERM from now on, in a node's executable only."""
    if in_executable():
        for signum in (signal.SIGINT, signal.SIGTERM):
            signal.signal(signum, _note)


def adopt(signals):
    """Count the signals an executable noted before this module was imported."""
    _came.extend(signals)


def came():
    """Return True when a SIGINT or SIGTERM came before ``run`` took over."""
    return bool(_came)
