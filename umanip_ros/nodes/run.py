"""What every node shares: its ``main()`` life cycle and how it declares its parameters.

:func:`run_node` is the Jazzy life cycle of ros2/demos with a shutdown in order: ``rclpy.init``,
build the node (a bad configuration logs one fatal line naming the parameter and exits with
status 1), spin until Ctrl-C, SIGTERM, an external shutdown or the node is done, then stop
spinning, shut the executor down, destroy the node and shut the context down, one after the
other (:mod:`umanip_ros.nodes.shutdown` says why rclpy's signal handlers are not used).
:func:`declare_parameters` declares a node's parameters from one table of defaults and
descriptions, all together at the top of its ``__init__`` (:func:`defaults` lists them for the
``config/<node>.yaml`` tests); :func:`refuse_bad_updates` checks the writable ones when they are
set; :func:`core_logger` hands the node's logger to the core's ``log(level, line)`` callbacks,
:func:`clock_ns` its clock to the core's ``clock()``.  :data:`SENDER_PARAMETERS` are those of
every node that commands the driver.
"""

import gc

from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import SingleThreadedExecutor
import rclpy.logging
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions

from umanip_ros.core.errors import ConfigError, UmanipError
from umanip_ros.core.robot import control
from umanip_ros.nodes.shutdown import StopRequest

#: The parameters of a node that sends commands to the driver: the core's, and ``plane_z``.
SENDER_PARAMETERS = {**control.SENDER_PARAMETERS, 'plane_z': (
    Parameter.Type.DOUBLE, 'height (m) of the plane held while vz is not commanded; unset: the '
                           "first pose's")}


def run_node(node_class, node_name, args=None, executor=None, done=None):
    """Run ``node_class()`` until it is stopped; returns the process exit status.

    ``executor(node)`` makes the executor that spins the node (default single-threaded);
    ``done(node)``, an rclpy ``Future``, ends the run once it completes (a node that ends by
    itself).  Call it from the main thread, as the last thing the process does: it handles SIGINT
    and SIGTERM (:class:`StopRequest`), and ignores them once the node is shut down.
    """
    stop = StopRequest(node_name)
    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
        try:
            node = node_class()
        except (UmanipError, ParameterException) as err:
            rclpy.logging.get_logger(node_name).fatal(f'cannot start: {err}')
            rclpy.try_shutdown()
            return 1
        spinner = executor(node) if executor is not None else SingleThreadedExecutor()
        # What start-up built (modules, the node) lives for the whole run: frozen, the garbage
        # collector no longer walks it, and a full collection takes microseconds instead of
        # tenths of a second (a stall of a control loop, a cost on every curation).
        gc.freeze()
        try:
            spinner.add_node(node)
            error = stop.spin(spinner, done(node) if done is not None else None)
        finally:
            spinner.shutdown()
            node.destroy_node()
            rclpy.try_shutdown()
    finally:
        stop.ignore_signals()
    if error is not None:
        raise error     # a callback failed: its traceback, after a clean shutdown
    return 0


def declare_parameters(node, table, writable=()):
    """Declare ``table`` ({name: (default, description)}) on ``node``; returns {name: value}.

    Every parameter is read-only but those named in ``writable``.  A default that is a
    :class:`rclpy.Parameter.Type` declares the parameter unset, of that type (value None).
    """
    return {name: node.declare_parameter(name, default, ParameterDescriptor(
        description=description, read_only=name not in writable)).value
        for name, (default, description) in table.items()}


def defaults(table):
    """The defaults of a parameter table: what ``config/<node>.yaml`` lists (not the unset)."""
    return {name: default for name, (default, _) in table.items()
            if not isinstance(default, Parameter.Type)}


def refuse_bad_updates(node, checks):
    """Refuse a change of a parameter whose check (``checks[name](value)``) raises ConfigError.

    The refusal's reason is the error's message, prefixed with the parameter's name.
    """
    def on_set(params):
        for param in params:
            try:
                checks.get(param.name, lambda value: None)(param.value)
            except ConfigError as err:
                return SetParametersResult(successful=False, reason=f'{param.name}: {err}')
        return SetParametersResult(successful=True)
    node.add_on_set_parameters_callback(on_set)


def core_logger(node):
    """``log(level, line)`` onto the node's logger, for the core's ``log`` callbacks.

    ``level`` is ``'info'``, ``'warn'`` or ``'error'``.
    """
    logger = node.get_logger()

    def log(level, line):
        # One call per severity: rclpy refuses a call site whose severity changes.
        if level == 'error':
            logger.error(line)
        elif level == 'warn':
            logger.warning(line)
        else:
            logger.info(line)
    return log


def clock_ns(node):
    """``clock()``: the time of ``node``'s clock in integer ns (simulated time included), as
    ``node.get_clock().now().nanoseconds`` gives it, without building a ``Time`` per call: the
    relay reads the clock at every input, a thousand times a second."""
    handle = node.get_clock().handle

    def now():
        with handle:
            return handle.get_now().nanoseconds
    return now
