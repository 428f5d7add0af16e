"""Parameter declaration with descriptions and ranges, the same way in every node."""

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import ParameterUninitializedException
from rclpy.parameter import Parameter


def declare(node, name, default, description, value_range=None, read_only=False,
            param_type=None):
    """Declare one parameter with a descriptor; return its current value."""
    descriptor = ParameterDescriptor(description=description, read_only=read_only)
    if value_range is not None:
        low, high = value_range
        if isinstance(default, int) and not isinstance(default, bool):
            descriptor.integer_range = [IntegerRange(from_value=int(low), to_value=int(high),
                                                     step=0)]
        else:
            descriptor.floating_point_range = [FloatingPointRange(
                from_value=float(low), to_value=float(high), step=0.0)]
    if param_type is not None:
        # an empty list has no type of its own: say which it is
        node.declare_parameter(name, param_type, descriptor)
        try:
            return node.get_parameter(name).value
        except ParameterUninitializedException:
            return default
    return node.declare_parameter(name, default, descriptor).value


STRING_ARRAY = Parameter.Type.STRING_ARRAY
INTEGER_ARRAY = Parameter.Type.INTEGER_ARRAY
DOUBLE_ARRAY = Parameter.Type.DOUBLE_ARRAY
