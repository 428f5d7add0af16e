#!/usr/bin/env python3
"""
Benchmark (issue #34): the map server's tile selection while long work runs beside it.

A real map_server process on an isolated ROS domain, fed joint states at 50 Hz by this
process, selects a tile every 100 ms; the bench keeps when each tile info arrives. The
longest gap between two infos (and the 99th percentile) is printed for each phase:

- ``idle``: ``--seconds`` with nothing else to do;
- ``calibrate``: a ``~/calibrate`` of a map of ``--tiles`` ideal tiles of the default
  robot (15 units), and the build of its model that follows (in a child process, then
  in a thread of the server's);
- ``hostile``: ``~/calibrate`` calls on a robot URDF of 60 MB (within the 64 MiB read
  limit: a comment of padding), one of 5000 joints, and a FIFO;
- ``big model``: a server started on a map of 1260 units (a random skin on the default
  robot, ``sim.random_skin``) with its skin model file and ``tile_source auto`` at a pose
  far from its tiles: the model's build, then its tile of 1260 units every period.

The target: no gap above 100 ms beyond the period. ``--busy-loop`` adds a process
spinning one core beside it.

    .venv/bin/python bench/bench_map_server.py [--tiles 300] [--seconds 5] [--busy-loop]
"""

import argparse
import os
import subprocess
import sys
import tempfile
import threading
import time

import numpy as np
from sensor_msgs.msg import JointState
from skin_reflex.bringup.domains import next_domain_id
from skin_reflex.bringup.processes import Bringup
from skin_reflex.clients.graph_client import GraphClient
from skin_reflex.core.compare import ideal_lateral
from skin_reflex.core.robot_model import RobotModel
from skin_reflex.core.smmap import SensoryMotorMap, Tile
from skin_reflex.ros import messages
from skin_reflex.ros.paths import default_urdf
from skin_reflex.sim.random_skin import random_skin
from std_msgs.msg import String
from std_srvs.srv import Trigger

PERIOD_S = 0.1


def ideal_map(text, path, poses):
    truth = RobotModel(text)
    smmap = SensoryMotorMap()
    for pose in poses:
        jacobian, rest = truth.unit_readings(truth.joint_names, pose)
        smmap.add(Tile(truth.su_ids, truth.joint_names, pose,
                       np.array([ideal_lateral(c) for c in jacobian]), method='regression',
                       jacobian=jacobian, gravity=rest))
    smmap.save(path)
    return truth.joint_names


class Beat:
    """Joint states at a pose from a thread; when each tile info arrives."""

    def __init__(self, client, names, pose):
        self.client, self.names, self.pose = client, names, pose
        self.times = []
        client.subscribe(String, messages.ACTIVE_TILE_INFO, messages.LATCHED,
                         on_message=lambda msg: self.times.append(time.monotonic()))
        self.publisher = client.node.create_publisher(JointState, messages.JOINT_STATES,
                                                      messages.RELIABLE)
        self.running = True
        threading.Thread(target=self.publish, daemon=True).start()

    def publish(self):
        while self.running:
            msg = JointState(name=list(self.names), position=[float(q) for q in self.pose])
            msg.header.stamp = self.client.node.get_clock().now().to_msg()
            self.publisher.publish(msg)
            time.sleep(0.02)

    def gaps(self, start, end):
        times = [t for t in self.times if start <= t <= end]
        steps = np.diff([start] + times + [end])
        return float(steps.max()), float(np.percentile(steps, 99)), len(times)


def report(name, beat, start, end):
    longest, p99, count = beat.gaps(start, end)
    print(f'{name:>28}: {count} tiles in {end - start:.1f} s, longest gap {1000 * longest:.0f} '
          f'ms, p99 {1000 * p99:.0f} ms', flush=True)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--tiles', type=int, default=300)
    parser.add_argument('--seconds', type=float, default=5.0)
    parser.add_argument('--busy-loop', action='store_true')
    args = parser.parse_args()
    # the busy loop as the other benches start it: a process spinning one core
    busy = (subprocess.Popen([sys.executable, '-c', 'while True: pass'])
            if args.busy_loop else None)
    domain = next_domain_id()
    os.environ['ROS_DOMAIN_ID'] = str(domain)
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    with tempfile.TemporaryDirectory() as folder:
        text = open(default_urdf(), encoding='utf-8').read()
        rng = np.random.default_rng(1)
        names = ideal_map(text, os.path.join(folder, 'map.yaml'),
                          rng.uniform(-1.5, 1.5, (args.tiles, 7)))
        robot = os.path.join(folder, 'robot.urdf')
        with open(robot, 'w', encoding='utf-8') as f:
            f.write(text)
        bringup = Bringup(domain, os.path.join(folder, 'logs'))
        client = GraphClient('bench_map_server', env_domain_id=domain)
        try:
            node = bringup.start('map_server', use_sim_time=False,
                                 map_file=os.path.join(folder, 'map.yaml'), robot_urdf=robot,
                                 tile_source='auto')
            beat = Beat(client, names, np.full(7, 0.1))
            client.wait(lambda: len(beat.times) > 5, 60.0, 'tiles')
            start = time.monotonic()
            client.spin_for(args.seconds)
            report('idle', beat, start, time.monotonic())
            start = time.monotonic()
            answer = client.call(Trigger, '/map_server/calibrate', timeout_s=600.0)
            called = time.monotonic()
            client.spin_for(args.seconds)        # the model's build follows
            print(f'  calibrate: {answer.message.splitlines()[0]} in {called - start:.1f} s')
            report(f'calibrate ({args.tiles} tiles)', beat, start, time.monotonic())
            for what, fill in (('60 MB URDF', 'padding'), ('5000 joints', 'chain'),
                               ('a FIFO', 'fifo')):
                os.unlink(robot)
                if fill == 'fifo':
                    os.mkfifo(robot)
                elif fill == 'padding':
                    with open(robot, 'w', encoding='utf-8') as f:
                        f.write(text.replace('<robot ', '<!-- ' + 'x' * 60_000_000 + ' -->'
                                             '<robot ', 1))
                else:
                    chain = ''.join(
                        f'<link name="c{k}"/><joint name="c{k}_j" type="revolute"><parent '
                        f'link="{"lbr_iiwa_link_0" if k == 0 else f"c{k - 1}"}"/><child '
                        f'link="c{k}"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" '
                        'effort="1" velocity="1"/></joint>' for k in range(5000))
                    with open(robot, 'w', encoding='utf-8') as f:
                        f.write(text.replace('</robot>', chain + '</robot>'))
                start = time.monotonic()
                answer = client.call(Trigger, '/map_server/calibrate', timeout_s=600.0)
                client.spin_for(1.0)
                print(f'  {what}: {answer.message[:110]}')
                report(f'hostile: {what}', beat, start, time.monotonic())
            beat.running = False
            bringup.nodes.pop('map_server').stop()
            # a whole-body skin's model, far from its tiles
            skin, _ = random_skin(text, 1260, np.random.default_rng(2))
            model_file = os.path.join(folder, 'big_skin.urdf')
            with open(model_file, 'w', encoding='utf-8') as f:
                f.write(skin)
            names = ideal_map(skin, os.path.join(folder, 'big.yaml'), np.zeros((3, 7)))
            start = time.monotonic()
            node = bringup.start('map_server', use_sim_time=False,
                                 map_file=os.path.join(folder, 'big.yaml'),
                                 skin_model_file=model_file, tile_source='auto')
            beat = Beat(client, names, np.full(7, 1.2))
            client.wait(lambda: beat.times, 60.0, 'tiles of the big map')
            first = beat.times[0]
            client.wait(lambda: 'skin model' in node.output() and 'active tile: the skin '
                        "model's" in node.output(), 120.0, 'the big model in use')
            in_use = time.monotonic()
            client.spin_for(args.seconds)
            print(f'  big model: first tile {first - start:.1f} s after start, the model in '
                  f'use {in_use - first:.1f} s after it')
            report('big model (1260 units)', beat, first, time.monotonic())
            beat.running = False
        finally:
            bringup.stop()
            client.close()
            if busy is not None:
                busy.kill()
                busy.wait()


if __name__ == '__main__':
    main()
