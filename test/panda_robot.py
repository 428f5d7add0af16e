"""The Franka Panda of pybullet_data as a user has it: its fingers fixed, its meshes found."""

from pathlib import Path

import pybullet_data


def panda_urdf_text():
    """Return the Panda's URDF text, its two finger joints fixed."""
    source = Path(pybullet_data.getDataPath(), 'franka_panda')
    text = (source / 'panda.urdf').read_text().replace('package://', f'{source}/')
    for finger in ('panda_finger_joint1', 'panda_finger_joint2'):
        text = text.replace(f'<joint name="{finger}" type="prismatic">',
                            f'<joint name="{finger}" type="fixed">')
    return text
