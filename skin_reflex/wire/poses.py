"""
A poses file: the key poses the explorer explores, a YAML list of ``{joint: position}``.

``config/key_poses.yaml`` (the default robot's, like the paper's poses I and II) is one;
``python -m skin_reflex explore --poses`` takes any. Joints are named as the robot or as
the map names them (``joint_name_map``); positions in rad. A top-level ``poses:`` key
holding the list is read too.
"""

import numpy as np
from skin_reflex.wire.yaml_text import read_yaml_file


def load_poses(path):
    """Return the poses of a YAML file (a list of {joint: position}), or raise ValueError."""
    if not path:
        raise ValueError('no key_poses_file set')
    data = read_yaml_file(path, 'poses file')
    if isinstance(data, dict) and 'poses' in data:
        data = data['poses']
    if not isinstance(data, list) or not data:
        raise ValueError(f'poses file {path} must hold a non-empty list of '
                         '{joint name: position} maps')
    poses = []
    for n, pose in enumerate(data, start=1):
        if not isinstance(pose, dict) or not pose:
            raise ValueError(f'pose {n} of {path} is not a {{joint name: position}} map')
        try:
            values = {str(k): float(v) for k, v in pose.items()}
        except (TypeError, ValueError):
            raise ValueError(f'pose {n} of {path} holds a position that is not a number') \
                from None
        if not all(np.isfinite(list(values.values()))):
            raise ValueError(f'pose {n} of {path} holds NaN or infinity')
        poses.append(values)
    return poses
