"""
Work on untrusted input in a child process: a crash or a hang there is a failed call.

The kinematics library can crash on a hostile URDF (a segfault in its parser, an
allocation of gigabytes), and a crash in a node's process ends the node. What may meet
such a file (the calibration, the first build of a skin model) runs here instead: in a
child Python with an address-space limit (``memory_bytes``), one BLAS thread, and a time
limit, given its arguments and answering its result as JSON (no pickles: the child ran
on hostile input). ``run_isolated`` raises ``IsolationError`` saying what became of it;
an error the function itself raised comes back as the same type when it is one of
``errors``. The caller can stop the wait (``cancelled``): a node shutting down kills it.

The child is ``python -m skin_reflex.core.isolation``: it reads the request on stdin.
"""

import importlib
import json
import os
import signal
import subprocess
import sys
import time

MEMORY_BYTES = 4 * 1024 * 1024 * 1024
POLL_S = 0.1


class IsolationError(RuntimeError):
    """Work in a child process that crashed, ran out of time or memory, or was stopped."""


def run_isolated(function, kwargs, timeout_s, what, memory_bytes=MEMORY_BYTES,
                 cancelled=None, errors=()):
    """
    Return function(**kwargs) computed in a child process (JSON in and out).

    ``function``: 'module:name'. ``errors``: exception types the function raises on bad
    input, raised here again with its message. Else IsolationError: it crashed, took
    longer than timeout_s, ran out of memory_bytes, or ``cancelled()`` became true.
    """
    request = json.dumps({'function': function, 'kwargs': kwargs,
                          'memory_bytes': int(memory_bytes)}).encode('utf-8')
    env = dict(os.environ, OPENBLAS_NUM_THREADS='1', OMP_NUM_THREADS='1',
               MKL_NUM_THREADS='1')
    child = subprocess.Popen([sys.executable, '-m', 'skin_reflex.core.isolation'],
                             stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, env=env, start_new_session=True)
    deadline = time.monotonic() + timeout_s
    pending = request
    try:
        while True:
            try:
                out, err = child.communicate(pending, timeout=POLL_S)
                break
            except subprocess.TimeoutExpired:
                pending = None
                if cancelled is not None and cancelled():
                    raise IsolationError(f'{what}: stopped (the node is shutting down)')
                if time.monotonic() > deadline:
                    raise IsolationError(f'{what}: took longer than {timeout_s:g} s: stopped')
    finally:
        if child.poll() is None:
            child.kill()
            child.communicate()
    if child.returncode < 0:
        name = signal.Signals(-child.returncode).name
        raise IsolationError(f'{what}: the work crashed ({name}) on its input')
    try:
        answer = json.loads(out.decode('utf-8'))
    except ValueError:
        last = err.decode('utf-8', 'replace').strip().splitlines()[-1:] or ['no output']
        raise IsolationError(f'{what}: the work failed (exit {child.returncode}): '
                             f'{last[0][:300]}') from None
    if 'result' in answer:
        return answer['result']
    for error in errors:
        if error.__name__ == answer.get('error'):
            raise error(answer['message'])
    raise IsolationError(f'{what}: {answer.get("message")}')


def main():
    """Run the request on stdin; write {'result'} or {'error', 'message'} on stdout."""
    request = json.load(sys.stdin)
    # the answer alone on stdout: whatever the work prints (a C library too) goes to stderr
    answer_fd = os.dup(1)
    os.dup2(2, 1)
    import resource
    limit = request['memory_bytes']
    resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
    try:
        module, name = request['function'].split(':')
        result = getattr(importlib.import_module(module), name)(**request['kwargs'])
        answer = {'result': result}
    except MemoryError:
        answer = {'error': 'MemoryError',
                  'message': f'it needed more than the {limit} bytes of memory allowed'}
    except RecursionError:
        answer = {'error': 'RecursionError', 'message': 'it nests too deep to be read'}
    except Exception as err:  # noqa: B902  every failure is the answer, said in one line
        answer = {'error': type(err).__name__, 'message': str(err) or type(err).__name__}
    with os.fdopen(answer_fd, 'w', encoding='utf-8') as stream:
        json.dump(answer, stream)


if __name__ == '__main__':
    main()
