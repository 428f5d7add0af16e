from glob import glob
import os

from setuptools import find_packages, setup

package_name = 'skin_reflex'


def data_folder(folder):
    """Return the data_files entries of a folder, one per sub-folder (glob does not recurse)."""
    entries = []
    for root, _dirs, files in os.walk(folder):
        if files:
            entries.append((os.path.join('share', package_name, root),
                            [os.path.join(root, f) for f in files]))
    return entries


setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml') + glob('config/*.rviz')),
        ('share/' + package_name + '/launch', glob('launch/*.launch.py')),
    ] + data_folder('urdf'),
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='skin_reflex developers',
    maintainer_email='skin_reflex@example.com',
    description='Self-organizing sensory-motor map for low-level touch reactions.',
    license='Apache-2.0',
    tests_require=['pytest'],
    # each executable is scripts/skin_reflex_node under its node's name (a link to it):
    # its first lines take a Ctrl-C over before the interpreter reads anything more
    scripts=[os.path.join('scripts', name) for name in (
        'kuka_sim', 'skin_bridge', 'pose_explorer', 'map_server', 'reflex_mixer',
        'reflex_path')],
)
