"""
Each node's parameters as one table: declared from it, checked by it, documented from it.

A node lists its parameters as ``Param`` rows (name, default, description, range or
choices, read-only); ``declare_table`` declares them all with a ``ParameterDescriptor``
each and returns a ``Settings``: the values by the parameters' own names, kept up to date
as live ones are set (``settings.max_velocity_rad_s``). A value outside a row's choices
is refused at start (``StartupError``) and at ``ros2 param set``, with the choices.
``config/skin_reflex.yaml`` and ``doc/parameters.md`` are written from the same tables
(``python -m skin_reflex params``), and tests check both against them, so the file, the
nodes and the documentation cannot drift apart.

Every parameter has a value after start-up, as ``ros2 param dump`` needs: rclpy's
GetParameters answers nothing at all when one asked-for parameter is unset, which an
empty typed list (``joints``, ``su_ids``) would be if declared by type alone. A default
that depends on the machine (the installed URDF and key poses, the map under ROS_HOME,
a UDP port from the domain id) is ``''`` or 0 in the table and the file, and is set to
what it stands for at start, so that ``ros2 param get`` shows the value in use.
"""

from dataclasses import dataclass
import types
import typing

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
from rclpy.exceptions import ParameterException, ParameterUninitializedException
from rclpy.parameter import Parameter
from skin_reflex.core.joint_names import JointNameError, JointNames
from skin_reflex.ros import scheduling
from skin_reflex.ros.node_main import StartupError

STRING_ARRAY = Parameter.Type.STRING_ARRAY
INTEGER_ARRAY = Parameter.Type.INTEGER_ARRAY
DOUBLE_ARRAY = Parameter.Type.DOUBLE_ARRAY


@dataclass(frozen=True)
class Param:
    """One row of a node's parameter table."""

    name: str
    default: object
    description: str
    value_range: tuple = None            # (low, high), inclusive
    read_only: bool = False
    list_type: Parameter.Type = None     # the element type of a list default
    # resolve(node) gives what the default stands for (an install path, a port from the
    # domain id): the value shown and used when the default is left as it is
    resolve: typing.Callable = None
    choices: tuple = None                # the values it may take (each element, for a list)

    def refusal(self, value):
        """Return why value is not one of the choices, or None."""
        if self.choices is None:
            return None
        values = value if isinstance(value, (list, tuple)) else [value]
        wrong = [v for v in values if v not in self.choices]
        if not wrong:
            return None
        return (f'unknown {self.name} {wrong[0] if len(wrong) == 1 else wrong!r}: it is not '
                f'one of {list(self.choices)}')

    @property
    def type(self):  # noqa: A003  the parameter's type, as rclpy names it
        """Return the rclpy parameter type of this row."""
        if self.list_type is not None:
            return self.list_type
        return Parameter.Type.from_parameter_value(self.default)

    def descriptor(self, read_only=None):
        """Return the ParameterDescriptor of this row."""
        descriptor = ParameterDescriptor(
            description=self.description, type=self.type.value,
            read_only=self.read_only if read_only is None else read_only)
        if self.value_range is not None:
            low, high = self.value_range
            if self.type == Parameter.Type.INTEGER:
                descriptor.integer_range = [IntegerRange(from_value=int(low),
                                                         to_value=int(high), step=0)]
            else:
                descriptor.floating_point_range = [FloatingPointRange(
                    from_value=float(low), to_value=float(high), step=0.0)]
        return descriptor


class Settings(types.SimpleNamespace):
    """A node's parameters by their own names (``settings.x`` or ``settings['x']``)."""

    def __getitem__(self, name):
        return getattr(self, name)


def declare_table(node, table):
    """
    Declare every row of a table on a node; return its Settings, kept up to date.

    A value outside a row's choices stops the start (StartupError) and is refused live.
    """
    settings = Settings()
    rows = {row.name: row for row in table}
    for row in table:
        value = declare_row(node, row)
        reason = row.refusal(value)
        if reason is not None:
            raise StartupError(f'parameter {row.name}: {reason}')
        setattr(settings, row.name, value)

    def check(parameters):
        for parameter in parameters:
            row = rows.get(parameter.name)
            reason = row.refusal(parameter.value) if row is not None else None
            if reason is not None:
                return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def keep(parameters):
        for parameter in parameters:
            if parameter.name in rows:
                setattr(settings, parameter.name, parameter.value)
    node.add_on_set_parameters_callback(check)
    node.add_post_set_parameters_callback(keep)
    return settings


def declare_row(node, row):
    """Declare one row; return its value, or raise StartupError saying why not."""
    # a row that is set after declaring (a typed empty list, a resolved path) is declared
    # writable first, and made read-only once it holds its value
    settable = row.list_type is not None or row.resolve is not None
    try:
        if row.list_type is not None:
            descriptor = row.descriptor(read_only=False)
            descriptor.type = 0   # rclpy sets it from the type argument
            node.declare_parameter(row.name, row.list_type, descriptor)
        else:
            node.declare_parameter(row.name, row.default, row.descriptor(
                read_only=False if settable else None))
        try:
            value = node.get_parameter(row.name).value
        except ParameterUninitializedException:
            value = None
        if value is None:
            value = list(row.default)
            node.set_parameters([Parameter(row.name, row.list_type, value)])
        if row.resolve is not None and value == row.default:
            value = row.resolve(node)
            node.set_parameters([Parameter(row.name, row.type, value)])
        if settable and row.read_only:
            node.set_descriptor(row.name, row.descriptor())
    except ParameterException as err:
        raise StartupError(f'parameter {row.name}: {err} ({row.description})') \
            from None
    return value


# one value for several nodes: the parameter file sets it once, in its /** section
JOINT_NAME_MAP = Param(
    'joint_name_map', [], 'MAP_NAME=ROBOT_NAME entries: what a joint of the map is called on '
    'this robot (a joint not listed: the same name); one list for map_server, reflex_mixer '
    'and pose_explorer', read_only=True, list_type=STRING_ARRAY)
# every node: how the kernel schedules its process (skin_reflex.ros.scheduling)
NICE = Param(
    scheduling.NICE, scheduling.DEFAULT_NICE, 'nice value of every thread of the process: below 0 '
    'the 1 kHz path runs before normal work on a busy machine (needs CAP_SYS_NICE or an '
    'RLIMIT_NICE; without: one warning, 0)', (-20, 19), read_only=True)
REALTIME_PRIORITY = Param(
    scheduling.PRIORITY, scheduling.DEFAULT_PRIORITY, 'SCHED_FIFO priority of every thread of '
    "the process, as ros2_control's controller_manager runs its loop (needs an rtprio "
    'limit; without: one warning); 0: the normal scheduler. It starves normal processes '
    'when real-time work exceeds the machine', (0, 99), read_only=True)
SCHEDULING = (NICE, REALTIME_PRIORITY)
SHARED = (JOINT_NAME_MAP,) + SCHEDULING


def joint_names(node, value):
    """Return the JointNames of a joint_name_map value (said once), or raise StartupError."""
    try:
        names = JointNames(value)
    except JointNameError as err:
        raise StartupError(str(err)) from None
    if names:
        node.get_logger().info(names.describe())
    return names


def yaml_value(row):
    """Return the YAML text of a row's default, typed as rcl reads it (1.0 stays a double)."""
    value = row.default
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, str):
        return "''" if not value else repr(value).replace('"', "'")
    if isinstance(value, (list, tuple)):
        return '[' + ', '.join(yaml_value(Param('', v, '')) for v in value) + ']'
    return str(value)


def skin_port(node):
    """Return the skin's UDP port of a node's ROS domain: 47800 + ROS_DOMAIN_ID."""
    return SKIN_PORT_BASE + node.context.get_domain_id()


SKIN_PORT_BASE = 47800
