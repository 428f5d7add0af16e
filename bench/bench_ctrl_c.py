#!/usr/bin/env python3
"""
Benchmark (issue #35): Ctrl-C at any moment of the real ``ros2 launch``, quiet or busy.

Each cycle starts ``ros2 launch skin_reflex skin_reflex.launch.py`` in a session of its
own, waits a random time within ``--within`` seconds (start-up included: the nodes
may still be importing), and sends SIGINT to the whole process group, as a terminal's
Ctrl-C does. A cycle is clean when every node process "finished cleanly" (exit 0), no
process died, and nothing printed a traceback or a watchdog's dump; the launch has
``--timeout`` seconds to end. A SIGINT in the launch's own first second finds it still
importing: it takes no notice, and then a second SIGINT is sent, as a user presses
Ctrl-C again (counted, and printed). The bench prints each unclean cycle with the lines that
made it so, and the count.

It needs the real ``ros2`` command line and the package built with colcon (never in CI):
``--setup`` is the workspace's ``install/setup.bash``, ``--path`` is put before PATH
(the venv holding ros2cli and launch). ``--busy-loop`` adds a process spinning one core.

    .venv/bin/python bench/bench_ctrl_c.py --setup /tmp/ws/install/setup.bash \
        --path /tmp/ros2venv/bin [--cycles 60] [--within 15] [--busy-loop]
"""

import argparse
import os
import random
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time

from skin_reflex.bringup.domains import next_domain_id

UNCLEAN = re.compile(r'Traceback|Timeout \(|process has died|exit code [^0]|'
                     r'KeyboardInterrupt|Segmentation|core dumped')


def cycle(args, domain, log_path, delay_s):
    """
    Run one launch, Ctrl-C it after delay_s; return (clean, processes, why not, swallowed).

    ``swallowed``: the launch had not started its own handlers yet and ignored the
    Ctrl-C, so a second one was sent; the cycle is judged on what followed.
    """
    command = (f'source {args.setup} && exec ros2 launch skin_reflex skin_reflex.launch.py '
               f'{" ".join(args.launch_args)}')
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               PATH=f'{args.path}:{os.environ["PATH"]}', PYTHONUNBUFFERED='1')
    with open(log_path, 'w') as log:
        launch = subprocess.Popen(['bash', '-c', command], stdout=log, stderr=subprocess.STDOUT,
                                  env=env, start_new_session=True)
        try:
            time.sleep(delay_s)
            os.killpg(launch.pid, signal.SIGINT)
            rc = wait(launch, args.timeout)
            swallowed = rc is None and 'user interrupted with ctrl-c' not in read(log_path)
            if swallowed:
                # ros2 launch itself was still starting (its own imports) and took no
                # notice; the user presses Ctrl-C again
                os.killpg(launch.pid, signal.SIGINT)
                rc = wait(launch, args.timeout)
        finally:
            try:
                os.killpg(launch.pid, signal.SIGKILL)    # whatever is left of the group
            except ProcessLookupError:
                pass
            launch.wait()
    text = read(log_path)
    started = len(re.findall(r'process started with pid', text))
    finished = len(re.findall(r'process has finished cleanly', text))
    why = [line for line in text.splitlines() if UNCLEAN.search(line)]
    if rc is None:
        why.append(f'the launch did not end within {args.timeout:g} s')
    elif rc != 0:
        why.append(f'the launch ended with {rc}')
    if finished != started:
        why.append(f'{started} processes started, {finished} finished cleanly')
    return not why, started, why, swallowed


def wait(process, timeout_s):
    try:
        return process.wait(timeout_s)
    except subprocess.TimeoutExpired:
        return None


def read(path):
    with open(path, encoding='utf-8', errors='replace') as f:
        return f.read()


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--setup', required=True, help="the workspace's install/setup.bash")
    parser.add_argument('--path', default='', help='put before PATH (the ros2 CLI venv)')
    parser.add_argument('--cycles', type=int, default=60)
    parser.add_argument('--within', type=float, default=15.0,
                        help='the SIGINT comes at a random time within this many seconds')
    parser.add_argument('--timeout', type=float, default=30.0)
    parser.add_argument('--busy-loop', action='store_true')
    parser.add_argument('--seed', type=int, default=1)
    parser.add_argument('--keep', default='', help='a folder to copy the logs of unclean '
                        'cycles to')
    parser.add_argument('launch_args', nargs='*', help='name:=value arguments of the launch')
    args = parser.parse_args()
    rng = random.Random(args.seed)
    busy = (subprocess.Popen([sys.executable, '-c', 'while True: pass'])
            if args.busy_loop else None)
    domain = next_domain_id()
    clean = swallowed = 0
    try:
        with tempfile.TemporaryDirectory(prefix='bench_ctrl_c_') as folder:
            for n in range(args.cycles):
                delay_s = rng.uniform(0.0, args.within)
                ok, started, why, again = cycle(args, domain,
                                                os.path.join(folder, f'{n}.log'), delay_s)
                clean += ok
                swallowed += again
                if not ok and args.keep:
                    os.makedirs(args.keep, exist_ok=True)
                    shutil.copy(os.path.join(folder, f'{n}.log'), args.keep)
                if not ok:
                    print(f'cycle {n}: SIGINT after {delay_s:.2f} s, {started} processes: '
                          'unclean:', *why[:12], sep='\n  ', flush=True)
    finally:
        if busy is not None:
            busy.kill()
            busy.wait()
    print(f'{clean} of {args.cycles} cycles clean (SIGINT within {args.within:g} s'
          f'{", a busy loop beside" if busy else ""}); in {swallowed} of them ros2 launch '
          'was still starting, ignored the first SIGINT, and was sent a second')


if __name__ == '__main__':
    main()
