#!/usr/bin/env python3
"""
Benchmark: the per-message work of the 1 kHz path, in this process, no DDS in between.

- skin_bridge: datagrams decoded per second of one core, 15 units' datagrams with the
  frames published as the node does: fed to ``on_datagram`` one at a time, and as the
  receive loop reads them (a frame's datagrams in the socket, one ``recvmmsg``);
- reflex_mixer: the time of one frame's command (``compute`` and ``output``: eqs. 7-8 or
  normal_dls with the tile mapping, the joints' box, the bounded solve, the ramp), p50
  and p99 in us, at 15 x 7, 100 x 7 and 1260 x 50 units x joints, nothing or some units
  touched, at random poses;
- the active tile's info (a YAML text with every unit's id, ten times a second): the map
  server's text written and the mixer's read (``parse_tile_info``), at 15 and 1260
  units, with libyaml's parser and emitter (the default where PyYAML has them) and with
  PyYAML's pure-Python ones, and the map server's text of the same info again (the arm
  at rest: ``TileInfoTexts``);
- pose_explorer, with ``--trace``: a pose's tile computed from the records of an
  exploration trace (``trace_dir``; ``make demo`` writes two to demo_report/traces), by
  each method: eq. 6 (paper_eq6) and the regression the explorer also runs for the
  tile's Jacobians, the explorer's own functions on its own records.

    .venv/bin/python bench/bench_compute.py [--datagrams 150000] [--frames 5000]
        [--trace demo_report/traces/exploration_<stamp>.npz]
"""

import argparse
import time

import numpy as np
import rclpy
from skin_reflex.wire import datagram


def bench_bridge(count):
    import socket
    from skin_reflex.nodes.skin_bridge import MAX_BATCH, SkinBridge
    units = list(range(1, 16))
    rclpy.init(args=['--ros-args', '-p', f'su_ids:={units}', '-p', 'listen_port:=47554',
                     '-p', 'use_sim_time:=false', '--log-level', 'warn'])
    node = SkinBridge()
    node.running = False    # its receive thread stops: this process feeds it
    datagrams = [datagram.encode_fields(u, seq, seq * 1000, 10 + seq % 5, -20, 256, 400, 2512)
                 for seq in range(1, count // len(units) + 1) for u in units]
    frames = [datagrams[k:k + len(units)] for k in range(0, len(datagrams), len(units))]
    start = time.perf_counter()
    for k, data in enumerate(datagrams):
        with node.lock:
            node.frames.take(node.frames.decode(data), start + k * 1e-3 / len(units))
    seconds = time.perf_counter() - start
    print(f'skin_bridge: {len(datagrams) / seconds:.0f} datagrams/s on one core, one at a '
          f'time ({1e6 * seconds / len(datagrams):.1f} us each, frames published included)')
    if node.receiver is None:
        print('skin_bridge: no recvmmsg here: the receive path is the one above')
    else:
        # as the receive loop takes them: a frame's datagrams waiting in the skin's
        # connected socket, read with one recvmmsg
        node.frames.set_units(units)
        rx, tx = (socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(2))
        rx.bind(('127.0.0.1', 0))
        tx.bind(('127.0.0.1', 0))
        rx.connect(tx.getsockname())
        tx.connect(rx.getsockname())
        node.sender, node.skin_socket = tx.getsockname(), rx
        busy = 0.0
        for frame in frames:
            for data in frame:
                tx.send(data)
            t = time.perf_counter()
            node.take(node.read_batch(rx, MAX_BATCH))
            busy += time.perf_counter() - t
        print(f'skin_bridge: {len(datagrams) / busy:.0f} datagrams/s on one core, a frame of '
              f'{len(units)} a recvmmsg, as the receive loop takes them '
              f'({1e6 * busy / len(datagrams):.1f} us each, the system call included)')
        rx.close()
        tx.close()
    node.close()
    node.destroy_node()
    rclpy.shutdown()


def bench_mixer(frames):
    """
    Time the mixer's command of a frame (core.mixer, no ROS).

    Eqs. 7-8 or normal_dls, the joints' box, the bounded solve and the ramp
    (``compute`` and ``output``).
    """
    import logging
    from skin_reflex.core.joint_names import JointNames
    from skin_reflex.core.mixer import Mixer
    from skin_reflex.ros.parameters.tables import MODALITIES_PARAMETER, REFLEX_MIXER
    from skin_reflex.ros.parameters.schema import Settings
    from skin_reflex.wire.joint_limits import JointLimits
    from skin_reflex.wire.tile_message import tile_identity
    settings = Settings(**{row.name: row.default for row in REFLEX_MIXER})
    settings.max_tile_distance_rad = 100.0
    modalities = MODALITIES_PARAMETER.default
    for (n_units, n_joints), reaction_name, touched in (
            ((15, 7), 'lateral_eq8', 0), ((15, 7), 'lateral_eq8', 3),
            ((15, 7), 'normal_dls', 3), ((100, 7), 'normal_dls', 10),
            ((1260, 50), 'lateral_eq8', 0), ((1260, 50), 'lateral_eq8', 10),
            ((1260, 50), 'normal_dls', 10)):
        settings.reaction = reaction_name
        joints = [f'j{k}' for k in range(n_joints)]
        mixer = Mixer(settings, modalities, {m: settings[f'psi.{m}'] for m in modalities},
                      [], JointNames(), logging.getLogger('bench'))
        mixer.limits_for = lambda names: JointLimits(
            tuple(names), np.full(len(names), -2.9), np.full(len(names), 2.9),
            np.full(len(names), 1.5), np.full(len(names), 10.0), np.full(len(names), np.inf))
        rng = np.random.default_rng(0)
        mixer.set_units(list(range(n_units)), [''], 0.0)    # as /skin/units comes
        table = rng.uniform(-1, 1, (n_units, n_joints))
        jacobian = rng.normal(scale=0.3, size=(n_units, 3, n_joints))
        mixer.set_tile_info({'su_ids': list(range(n_units)), 'dof_names': joints,
                             'distance': 0.0, 'jacobian': True,
                             **tile_identity(table, jacobian)}, 1e18)   # never stale here
        mixer.set_tile(table, 1e18)
        mixer.set_jacobian(jacobian, 1e18)
        times = []
        for k in range(frames):
            rho = np.zeros(n_units)
            rho[rng.choice(n_units, touched, replace=False)] = 1.0
            mixer.rho['proximity'][:] = rho
            wall = time.monotonic()
            mixer.set_joint_state(joints, rng.uniform(-2.9, 2.9, n_joints).tolist(), 0.0, wall)
            mixer.wall_now = wall
            t = time.perf_counter()
            mixer.output(mixer.compute(0.0), 0.0)
            times.append(time.perf_counter() - t)
        us = np.array(times[frames // 10:]) * 1e6
        print(f'| {n_units} x {n_joints} | {reaction_name} | {touched} | '
              f'{np.percentile(us, 50):.0f} | {np.percentile(us, 99):.0f} |')


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    parser.add_argument('--datagrams', type=int, default=150000)
    parser.add_argument('--frames', type=int, default=5000)
    parser.add_argument('--trace', help="an explorer trace (.npz): time a pose's tile")
    args = parser.parse_args()
    bench_bridge(args.datagrams)
    print('| units x joints | reaction | touched | p50 us | p99 us |')
    print('|---|---|---|---|---|')
    bench_mixer(args.frames)
    bench_tile_info()
    if args.trace:
        bench_tile(args.trace)


def bench_tile_info(repeats=20):
    """Time the active tile info's text, written, read and repeated, by YAML implementation."""
    from skin_reflex.core.smmap import Tile
    from skin_reflex.wire import tile_message, yaml_text
    implementations = [('libyaml', True)] if yaml_text.LIBYAML else []
    for n_units in (15, 1260):
        tile = Tile(tuple(range(1, n_units + 1)), tuple(f'joint_{k}' for k in range(7)),
                    np.zeros(7), np.zeros((n_units, 7)), method='regression')
        for name, libyaml in implementations + [('PyYAML alone', False)]:
            yaml_text.LIBYAML, kept = libyaml, yaml_text.LIBYAML
            try:
                text = tile_message.tile_info_text(0, 0.0123, tile, tile.su_ids,
                                                   tile.dof_names, 1, tile.lateral, None)
                tile_message.parse_tile_info(text)
                # the map server's: the same info as the period before is not written again
                texts = tile_message.TileInfoTexts()
                texts.text(0, 0.0123, tile, tile.su_ids, tile.dof_names, 1, tile.lateral, None)
                times = {}
                for what, work in (
                        ('written', lambda: tile_message.tile_info_text(
                            0, 0.0123, tile, tile.su_ids, tile.dof_names, 1, tile.lateral,
                            None)),
                        ('read', lambda: tile_message.parse_tile_info(text)),
                        ('repeated', lambda: texts.text(
                            0, 0.0123, tile, tile.su_ids, tile.dof_names, 1, tile.lateral,
                            None))):
                    t = time.perf_counter()
                    for _ in range(repeats):
                        work()
                    times[what] = 1000 * (time.perf_counter() - t) / repeats
            finally:
                yaml_text.LIBYAML = kept
            print(f'tile info of {n_units} units ({len(text)} characters), {name}: written '
                  f'{times["written"]:.2f} ms, read {times["read"]:.2f} ms, the same info again '
                  f'{times["repeated"]:.2f} ms')


def bench_tile(path, repeats=5):
    """Time a pose's tile from a trace's records, by method (the explorer's functions)."""
    from skin_reflex.core.regression import regress_jacobians
    from skin_reflex.core.weights import lateral_weights
    from skin_reflex.core.exploration import fill_gaps, record_motion
    from skin_reflex.ros.parameters.tables import POSE_EXPLORER
    defaults = {p.name: p.default for p in POSE_EXPLORER}
    trace = np.load(path)
    su_ids, joints = trace['su_ids'].tolist(), trace['joints'].tolist()
    records = []
    for d, joint in enumerate(joints):
        q = trace[f'q_{d}']
        records.append((joint, trace[f'accel_{d}'].astype(np.float64),
                        {'js': [(row[0], joints, row[1:].tolist()) for row in q]}))
    rate = defaults['skin_rate_hz']
    methods = {
        'paper_eq6': lambda joint, accel, record: lateral_weights(
            fill_gaps(accel, su_ids, joint), rate, defaults['frequency_hz'],
            noise_floor_m_s2=defaults['noise_floor_m_s2']),
        'regression': lambda joint, accel, record: regress_jacobians(*record_motion(
            record, joints, fill_gaps(accel, su_ids, joint), rate)),
    }
    for name, method in methods.items():
        times = []
        for _ in range(repeats):
            t = time.perf_counter()
            for joint, accel, record in records:
                method(joint, accel, record)
            times.append(time.perf_counter() - t)
        print(f'pose_explorer tile of one pose ({len(su_ids)} units x {len(joints)} joints, '
              f'{len(records[0][1])} frames a joint), {name}: {1000 * min(times):.0f} ms '
              f'(best of {repeats}), {1000 * np.median(times):.0f} ms median')


if __name__ == '__main__':
    main()
