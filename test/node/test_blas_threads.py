"""A node process runs numpy's BLAS on one thread (skin_reflex/nodes/__init__.py)."""

import os
import subprocess
import sys

import pytest

pytestmark = pytest.mark.environment

VARIABLES = ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS', 'MKL_NUM_THREADS')
COUNT = ('; import numpy, os; numpy.ones(4) @ numpy.ones(4); '
         'print(len(os.listdir("/proc/self/task")))')


def threads(code, **variables):
    """Return how many threads a fresh interpreter has after running code and numpy."""
    env = {k: v for k, v in os.environ.items() if k not in VARIABLES}
    env.update(variables)
    done = subprocess.run([sys.executable, '-c', code + COUNT], env=env, capture_output=True,
                          text=True, timeout=60, check=True)
    return int(done.stdout.split()[-1])


@pytest.mark.skipif((os.cpu_count() or 1) < 2, reason='OpenBLAS starts no worker on one core')
def test_a_node_process_starts_no_blas_worker_threads_unless_told_to():
    node = 'import skin_reflex.nodes.reflex_mixer'
    # what a node's executable imports: as few threads as with one BLAS thread asked for
    one = threads(node, OPENBLAS_NUM_THREADS='1', OMP_NUM_THREADS='1')
    assert threads(node) == one
    # the environment still decides where it says something: two BLAS threads, one more
    assert threads(node, OPENBLAS_NUM_THREADS='2', OMP_NUM_THREADS='2') > one
