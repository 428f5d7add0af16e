"""The main() every executable shares: init, spin, clean shutdown."""

import sys

import rclpy
from rclpy.executors import ExternalShutdownException


class StartupError(RuntimeError):
    """A node cannot start with its parameters; the message says why."""


def run(node_class, args=None):
    """Create the node, spin it until shutdown, and clean up; return the exit code."""
    rclpy.init(args=args)
    node = None
    code = 0
    try:
        node = node_class()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except StartupError as err:
        print(f'[{node_class.__name__}] cannot start: {err}', file=sys.stderr, flush=True)
        code = 2
    finally:
        if node is not None:
            close = getattr(node, 'close', None)
            if close is not None:
                close()
            node.destroy_node()
        rclpy.try_shutdown()
    return code
