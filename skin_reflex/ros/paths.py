"""Where the package's data folders (urdf/, config/) are: installed, or in the checkout."""

import os


def share_path(folder, name):
    """Return the path of a data file: share/skin_reflex/<folder>/<name> or the checkout's."""
    try:
        from ament_index_python.packages import get_package_share_directory
        path = os.path.join(get_package_share_directory('skin_reflex'), folder, name)
        if os.path.exists(path):
            return path
    except (ImportError, LookupError, OSError, ValueError):
        pass
    # a source checkout or an editable install: the folder beside the package
    checkout = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    return os.path.join(checkout, folder, name)


def ros_home():
    """Return ROS_HOME, as ros2 logs use it: $ROS_HOME, else ~/.ros."""
    return os.path.expanduser(os.environ.get('ROS_HOME') or os.path.join('~', '.ros'))


def default_map_file():
    """Return where the map server keeps its map unless told otherwise."""
    return os.path.join(ros_home(), 'skin_reflex', 'map.yaml')


DEFAULT_URDF_NAME = 'kuka_lbr_skin.urdf'


def default_urdf():
    """Return the path of the package's KUKA LBR with 15 skin units."""
    return share_path('urdf', DEFAULT_URDF_NAME)


def is_default_urdf(path):
    """Return True when a URDF path is the package's own KUKA (its poses are the defaults)."""
    return os.path.realpath(path) == os.path.realpath(default_urdf())


def default_joint_limits(urdf_path):
    """Return the installed joint_limits.yaml of a URDF: the KUKA's for its URDF, else ''."""
    return share_path('config', 'kuka_joint_limits.yaml') if is_default_urdf(urdf_path) else ''
