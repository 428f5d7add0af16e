"""
The joints' names in a map and on the robot: a map explored in simulation, used on a real arm.

A map names its joints (``dof_names``) as the robot it was explored on did: the sim's
URDF says ``lbr_iiwa_joint_1``, a real LBR's driver may say ``lbr_joint_1``. The
``joint_name_map`` parameter, one list shared by map_server, reflex_mixer and
pose_explorer, says what each map name is called on this robot, as ``MAP_NAME=ROBOT_NAME``
entries; a joint not listed has the same name on both. The nodes speak the robot's names
on the graph (``/joint_states``, their ``joints`` parameters) and the map's names in the
map. ``python -m skin_reflex map rename-joints`` renames a map file's joints for good.
"""

SEPARATOR = '='


class JointNameError(ValueError):
    """A joint-name map that cannot be used; the message says why."""


class JointNames:
    """The map's name of each robot joint, and the robot's of each map joint."""

    def __init__(self, entries=()):
        """Parse ``MAP_NAME=ROBOT_NAME`` entries; raise JointNameError saying what is wrong."""
        self.robot_of, self.map_of = {}, {}
        for entry in entries:
            map_name, sep, robot_name = str(entry).partition(SEPARATOR)
            map_name, robot_name = map_name.strip(), robot_name.strip()
            if not sep or not map_name or not robot_name or SEPARATOR in robot_name:
                raise JointNameError(f'joint_name_map entry {entry!r} is not '
                                     f'MAP_NAME{SEPARATOR}ROBOT_NAME')
            if map_name in self.robot_of:
                raise JointNameError(f'joint_name_map names the map joint {map_name!r} twice')
            if robot_name in self.map_of:
                raise JointNameError(f'joint_name_map names the robot joint {robot_name!r} '
                                     'twice')
            self.robot_of[map_name] = robot_name
            self.map_of[robot_name] = map_name

    def __bool__(self):
        return bool(self.robot_of)

    def entries(self):
        """Return the ``MAP_NAME=ROBOT_NAME`` entries this was made of."""
        return [f'{m}{SEPARATOR}{r}' for m, r in self.robot_of.items()]

    def to_map(self, robot_name):
        """Return the map's name of a robot joint."""
        return self.map_of.get(robot_name, robot_name)

    def to_robot(self, map_name):
        """Return the robot's name of a map joint."""
        return self.robot_of.get(map_name, map_name)

    def positions_to_map(self, positions):
        """
        Return {map name: position} from {robot name: position}.

        Raise JointNameError when two robot joints get one map name (``a=b`` on a robot
        that has a joint ``a`` of its own beside ``b``).
        """
        mapped = {self.to_map(name): value for name, value in positions.items()}
        if len(mapped) < len(positions):
            names = {}
            for name in positions:
                names.setdefault(self.to_map(name), []).append(name)
            twice = {m: r for m, r in names.items() if len(r) > 1}
            raise JointNameError(f'robot joints {twice} would share a map name: '
                                 f'{self.describe()}')
        return mapped

    def describe(self):
        """Return the mapping as a log line shows it."""
        if not self:
            return 'joint_name_map: none (the map names the joints as the robot does)'
        return 'joint_name_map: ' + ', '.join(f'{m}{SEPARATOR}{r}'
                                              for m, r in self.robot_of.items())
