"""
An exploration's records as a file: ``exploration_<ms>.npz``, for reports and benches.

One file a sequentially explored pose (``pose_explorer``'s ``trace_dir``): ``su_ids``,
``joints`` (the tile's, the map's names), ``pose``, ``lateral``, and for each joint d in
turn ``accel_<d>`` (frames x units x 3, m/s^2, float32), ``command_<d>`` (t, velocity)
and ``q_<d>`` (t, the joints' positions in ``joints`` order).
"""

import os
import time

import numpy as np


def write_trace(trace_dir, tile, records, robot_joints):
    """Write a pose's records {joint: record}; ``robot_joints``: the tile's joints, robot names."""
    os.makedirs(trace_dir, exist_ok=True)
    stamp = f'{int(time.time() * 1000)}'
    arrays = {'su_ids': np.array(tile.su_ids), 'joints': np.array(tile.dof_names),
              'pose': tile.pose, 'lateral': tile.lateral}
    for d, record in enumerate(records.values()):
        arrays[f'accel_{d}'] = np.stack(record['accel']).astype(np.float32)
        arrays[f'command_{d}'] = np.array(record['command'])
        names = record['js'][0][1]
        # the record's joint states name the robot's joints, the tile the map's
        arrays[f'q_{d}'] = np.array([[t] + [pos[names.index(j)] for j in robot_joints]
                                     for t, _, pos in record['js']])
    path = os.path.join(trace_dir, f'exploration_{stamp}.npz')
    np.savez_compressed(path, **arrays)
    return path
