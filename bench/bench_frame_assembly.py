#!/usr/bin/env python3
"""
Benchmark (issue #38): the bridge's procedure alone (core/frame_assembly), per frame.

A skin of ``--units`` units, its frames as version 2 section datagrams (``--sections``)
and as version 1 datagrams (one a unit), each frame's datagrams handed over as one read;
prints the time a frame costs (decode, checks, the frame handed on), without ROS.
``--v1-alone`` takes version 1 datagram by datagram (``decode`` and ``take``, as a bridge
before version 2 did), for a tree older than version 2 (PYTHONPATH=that tree).

    .venv/bin/python bench/bench_frame_assembly.py [--units 15 1260] [--sections 1 4]
"""

import argparse
import time
import types

import numpy as np
from skin_reflex.core.frame_assembly import FrameAssembler
from skin_reflex.wire import datagram

SETTINGS = types.SimpleNamespace(discovery_s=0.2, silence_timeout_s=0.05, freeze_samples=500,
                                 temperature_decimation=100)


class Quiet:
    def warn(self, text):
        pass

    info = warn


def assembler(ids):
    frames = FrameAssembler(SETTINGS, Quiet(), lambda units: None, lambda a, p, t: None)
    frames.set_units(ids)
    return frames


def v1_reads(ids, count):
    return [[datagram.encode_fields(u, k, 1000 * k, k % 7, 0, 256, 30, 2500) for u in ids]
            for k in range(1, count + 1)]


def timed(frames, reads, take):
    start = time.perf_counter()
    for k, read in enumerate(reads):
        take(frames, read, 1.0 + k * 1e-3)
    return (time.perf_counter() - start) / len(reads) * 1e6


def one_by_one(frames, read, now):
    for data in read:
        fields = frames.decode(data)
        if fields is not None:
            frames.take(fields, now)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    parser.add_argument('--units', type=int, nargs='+', default=[15, 1260])
    parser.add_argument('--sections', type=int, nargs='+', default=[1, 4])
    parser.add_argument('--frames', type=int, default=2000)
    parser.add_argument('--v1-alone', action='store_true')
    args = parser.parse_args()
    for n, sections in zip(args.units, args.sections):
        ids = list(range(1, n + 1))
        reads = v1_reads(ids, min(args.frames, 300))
        if args.v1_alone:
            print(f'{n} units, version 1 one by one: '
                  f'{timed(assembler(ids), reads, one_by_one):.0f} us a frame')
            continue
        per = n // sections
        batch = datagram.SectionBatch([(k, ids[k * per:(k + 1) * per if k < sections - 1
                                               else n]) for k in range(sections)])
        rng = np.random.default_rng(0)
        accel, proximity = rng.integers(-10, 10, (n, 3)), rng.integers(30, 40, n)
        sections_reads = []
        for k in range(1, args.frames + 1):
            accel[:, 0] = k % 7        # a live sensor's noise: a constant one is frozen
            batch.encode(k, 1000 * k, accel, proximity, np.full(n, 2500))
            sections_reads.append([bytes(batch.buffer[a:b]) for a, b in batch.rows])

        def together(frames, read, now):
            frames.take_datagrams(read, now)
        print(f'{n} units: version 2 ({sections} sections) '
              f'{timed(assembler(ids), sections_reads, together):.0f} us a frame, version 1 '
              f'{timed(assembler(ids), reads, together):.0f} us a frame', flush=True)


if __name__ == '__main__':
    main()
