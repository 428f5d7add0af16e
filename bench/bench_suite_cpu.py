#!/usr/bin/env python3
"""
Benchmark (issue #35): where the CPU of the lint, node and system tiers goes.

Runs a command (default: the three tiers as ``make test`` runs them) and reads every
process's CPU time (user + system) from ``/proc`` every ``--every`` seconds while it
runs, then prints the core-seconds of the processes that started after it, by kind: each
node executable, the xdist workers, the rest by their command line. A process's CPU is
its last reading, so one that lives less than a poll is missed, and the last poll's
worth of each is lost; the machine's busy core-seconds over the run (``/proc/stat``) are
printed beside, for what the polls did not see.

    .venv/bin/python bench/bench_suite_cpu.py [--every 0.3] [-- COMMAND ...]
"""

import argparse
import collections
import os
import re
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TIERS = [sys.executable, '-m', 'pytest', '-q', '-n', '3', '--dist', 'loadfile',
         'test/lint', 'test/node', 'test/system']
TICK = os.sysconf('SC_CLK_TCK')


def busy_core_seconds():
    """Return the machine's busy core-seconds since boot (all but idle and iowait)."""
    with open('/proc/stat', encoding='ascii') as stream:
        fields = [int(v) for v in stream.readline().split()[1:]]
    return (sum(fields) - fields[3] - fields[4]) / TICK


def processes():
    """Yield (pid, start in ticks since boot, CPU seconds) of every process now."""
    for pid in os.listdir('/proc'):
        if not pid.isdigit():
            continue
        try:
            with open(f'/proc/{pid}/stat', encoding='ascii', errors='replace') as stream:
                fields = stream.read().rsplit(')', 1)[1].split()
        except OSError:
            continue      # ended between the listing and the read
        yield pid, int(fields[19]), (int(fields[11]) + int(fields[12])) / TICK


def command_line(pid):
    try:
        with open(f'/proc/{pid}/cmdline', 'rb') as stream:
            return stream.read().replace(b'\0', b' ').decode(errors='replace').strip()
    except OSError:
        return ''


def kind_of(cmd):
    """Return the group a process's command line counts in."""
    node = re.search(r'skin_reflex\.nodes\.(\w+)', cmd)
    if node:
        return node.group(1)
    if 'execnet' in cmd or re.search(r'python\S* -u -c', cmd):
        return 'xdist workers'
    words = cmd.split()
    if '-m' in words and words.index('-m') + 1 < len(words):
        return ' '.join(words[words.index('-m') + 1:words.index('-m') + 3])
    return os.path.basename(words[0]) if words else '(ended before it was read)'


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    parser.add_argument('--every', type=float, default=0.3)
    parser.add_argument('command', nargs='*', help='default: the lint, node and system tiers')
    args = parser.parse_args()
    with open('/proc/uptime', encoding='ascii') as stream:
        since_boot = float(stream.readline().split()[0])
    first_tick = since_boot * TICK
    busy0, wall0 = busy_core_seconds(), time.monotonic()
    run = subprocess.Popen(args.command or TIERS, cwd=ROOT)
    seen = {}          # (pid, start) -> [command line, CPU seconds]
    while run.poll() is None:
        for pid, start, cpu in processes():
            if start < first_tick:
                continue       # older than the run
            entry = seen.get((pid, start))
            if entry is None:
                seen[(pid, start)] = [command_line(pid), cpu]
            else:
                entry[1] = cpu
        time.sleep(args.every)
    wall, busy = time.monotonic() - wall0, busy_core_seconds() - busy0
    totals, starts = collections.Counter(), collections.Counter()
    for cmd, cpu in seen.values():
        totals[kind_of(cmd)] += cpu
        starts[kind_of(cmd)] += 1
    print(f'exit {run.returncode}, {wall:.0f} s; the machine busy {busy:.0f} core-seconds, '
          f'{sum(totals.values()):.0f} of them seen in {len(seen)} processes\n')
    print('| processes | starts | core-seconds | each |')
    print('|---|---|---|---|')
    for kind, cpu in totals.most_common():
        if cpu >= 1.0:
            print(f'| {kind} | {starts[kind]} | {cpu:.0f} | {cpu / starts[kind]:.1f} |')
    return run.returncode


if __name__ == '__main__':
    raise SystemExit(main())
