"""
One thin module per executable.

Importing a node's module in its executable notes a Ctrl-C that comes before ``main``
runs (``skin_reflex.ros.early_signals``).

Importing a node (what its executable does first, before numpy loads) gives the process
one BLAS thread unless the environment says otherwise: the nodes' matrices are small,
and on a busy 2-core machine OpenBLAS's own threads contend with every other process
(a simultaneous pose's regression took 30 ms a record single-threaded beside two busy
loops, up to 475 ms with OpenBLAS's two threads; the explorer's record then waited, and
a sim running free went on meanwhile).
"""

import os

from skin_reflex.ros import early_signals

early_signals.install()     # first thing: a Ctrl-C while the rest is imported ends cleanly

for _variable in ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS', 'MKL_NUM_THREADS'):
    os.environ.setdefault(_variable, '1')
