"""The life cycle every node's ``main()`` shares, in the Jazzy style of ros2/demos.

``rclpy.init``, build the node (a bad configuration logs one fatal line naming the parameter and
exits with status 1), spin until Ctrl-C or an external shutdown, then destroy the node and shut
down cleanly.
"""

import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException

from umanip_ros.core.errors import UmanipError


def run_node(node_class, node_name, args=None, spin=None):
    """Run ``node_class()`` until shutdown; returns the process exit status.

    ``spin(node)`` replaces ``rclpy.spin`` (a node that needs its own executor, or one that ends
    by itself).
    """
    rclpy.init(args=args)
    try:
        node = node_class()
    except (UmanipError, ParameterException) as err:
        rclpy.logging.get_logger(node_name).fatal(f'cannot start: {err}')
        rclpy.try_shutdown()
        return 1
    try:
        (spin or rclpy.spin)(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0
