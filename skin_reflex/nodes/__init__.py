"""
One module per executable: parameters, publishers, subscriptions, services, timers.

What the nodes compute is in ``core/`` (the mixer, the exploration, the bridge's frames)
and ``sim/``. Importing a node's module in its executable notes a Ctrl-C that comes before
``main`` runs (``skin_reflex.ros.early_signals``; the executables, ``scripts/``, note one
from their first line and hand it over to ``start``), and gives the process one BLAS thread
unless the environment says otherwise: the nodes' matrices are small, and on a busy
2-core machine OpenBLAS's own threads contend with every other process, the 1 kHz loops
with them (doc/benchmarks.md).
"""

import importlib
import os

from skin_reflex.ros import early_signals

early_signals.install()     # first thing: a Ctrl-C while the rest is imported ends cleanly

for _variable in ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS', 'MKL_NUM_THREADS'):
    os.environ.setdefault(_variable, '1')


def start(argv0, came):
    """
    Run the node an executable is named for; return its exit code.

    ``came``: the signals the executable noted before this package was imported.
    """
    early_signals.adopt(came)
    module = importlib.import_module(f'skin_reflex.nodes.{os.path.basename(argv0)}')
    return module.main()
