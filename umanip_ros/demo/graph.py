"""The demo's ROS graph: its nodes in child processes or in this process, and its DDS domain.

:class:`Graph` starts the nodes of one phase of the demo, each as ``python -m
umanip_ros.nodes.<node>`` (the default) or all in this process on one multi-threaded executor
(``--embedded``), beside the demo's own node (:class:`umanip_ros.nodes.demo_watcher.DemoWatcher`).
:func:`set_ros_environment` gives the demo and its children a ``ROS_DOMAIN_ID`` of their own and
keeps discovery on the loopback interface.  rclpy is imported when a graph is built, so importing
the demo needs none.
"""

import json
import os
import random
import subprocess
import sys
import threading
from pathlib import Path

from umanip_ros.core.errors import ConfigError, UmanipError

# Fast DDS maps domain d to UDP ports 7400 + 250 d + ...; these stay clear of Linux's ephemeral
# port range (as in test/conftest.py); 0 is everyone's default and left out.
DOMAIN_IDS = (*range(1, 102), *range(215, 233))
#: node name -> (module, class)
NODES = {
    'iiwa_sim': ('umanip_ros.nodes.iiwa_sim', 'IiwaSimulator'),
    'ee_pose': ('umanip_ros.nodes.ee_pose', 'EndEffectorPublisher'),
    'scripted_teacher': ('umanip_ros.nodes.scripted_teacher', 'ScriptedTeacherNode'),
    'teleop_relay': ('umanip_ros.nodes.teleop_relay', 'TeleopRelay'),
    'curator': ('umanip_ros.nodes.curator', 'Curator'),
    'coach': ('umanip_ros.nodes.coach', 'Coach'),
    'policy': ('umanip_ros.nodes.policy', 'PolicyRunner'),
}
# Wall-clock bounds of waits that only a broken graph exceeds.
START_TIMEOUT_S = 60.0
CALL_TIMEOUT_S = 20.0
EMBEDDED_SWITCH_INTERVAL_S = 0.0005
#: Nodes that get a single-threaded executor of their own in one-process mode.
OWN_EXECUTOR = ('teleop_relay',)
#: Nodes that own the clock or need none (the coach's only time is its markers' stamps, the
#: curator reads no clock: a /clock subscription would cost each a callback every 10 ms of sim
#: time).
CLOCKLESS = ('iiwa_sim', 'ee_pose', 'coach', 'curator')
#: Nodes whose INFO lines would flood the console (a reset per trial; the coach's lines, which
#: the demo logs itself from its ~/status): WARN and up only.
QUIET = ('iiwa_sim', 'ee_pose', 'scripted_teacher', 'teleop_relay', 'policy', 'coach')


def set_ros_environment(domain_id=None):
    """Set (and return) this run's ``ROS_DOMAIN_ID``, discovery on localhost; before rclpy.init."""
    if domain_id is None:
        domain_id = random.SystemRandom().choice(DOMAIN_IDS)
    domain_id = int(domain_id)
    if not 0 <= domain_id <= 232:
        raise ConfigError(f'--domain-id: expected an id in 0..232, got {domain_id}')
    os.environ['ROS_DOMAIN_ID'] = str(domain_id)
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    return domain_id


def _ros_value(value):
    """A parameter value as ``--ros-args -p name:=value`` text (YAML)."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, (list, tuple)):
        return '[' + ', '.join(_ros_value(v) for v in value) + ']'
    if isinstance(value, str):
        # Quoted, so that YAML keeps 'y', 'on' or '1.0' strings.
        return json.dumps(value)
    return repr(value)


class Graph:
    """The nodes of one phase and the demo's own node, in this process or in child processes."""

    def __init__(self, processes, log_dir):
        import rclpy
        from rclpy.context import Context

        from umanip_ros.nodes.demo_watcher import DemoWatcher
        from umanip_ros.nodes.executor import MultiThreadedExecutor
        self.processes = processes
        self.log_dir = Path(log_dir)
        if processes:
            self.log_dir.mkdir(parents=True, exist_ok=True)
        if not processes:
            # Many threads of this process hand Python's lock back and forth around every
            # publish; with the default 5 ms switch interval each hand-back may wait that long,
            # and the simulator's thread crawls (the relay's main sets the same for itself).
            sys.setswitchinterval(EMBEDDED_SWITCH_INTERVAL_S)
        self._closing = threading.Event()
        self.context = Context()
        rclpy.init(context=self.context)
        self.nodes = {}
        self._own = {}
        self.children = {}
        self.watch = DemoWatcher(self.context, START_TIMEOUT_S, CALL_TIMEOUT_S)
        self.executor = MultiThreadedExecutor(num_threads=4, context=self.context)
        self.executor.add_node(self.watch)
        self._spinner = threading.Thread(target=self._spin_until_closed, args=(self.executor,),
                                         name='demo_executor', daemon=True)
        self._spinner.start()

    def start(self, name, **params):
        # Everybody follows the simulator's /clock, which it owns, but ee_pose: it stamps every
        # pose with its joint state's stamp and reads no clock, so /clock would only cost it CPU.
        params.setdefault('use_sim_time', name not in CLOCKLESS)
        module, cls_name = NODES[name]
        if self.processes:
            args = [a for k, v in params.items() for a in ('-p', f'{k}:={_ros_value(v)}')]
            inherit = name == 'curator'  # its training progress (ETA) belongs on the console
            out = None if inherit else open(self.log_dir / f'{name}.log', 'a')
            proc = subprocess.Popen([sys.executable, '-m', module, '--ros-args', *args],
                                    stdout=out, stderr=subprocess.STDOUT if out else None,
                                    env=os.environ.copy())
            self.children[name] = (proc, out)
            return proc
        import importlib
        from rclpy.logging import LoggingSeverity, set_logger_level
        from rclpy.parameter import Parameter
        cls = getattr(importlib.import_module(module), cls_name)
        overrides = [Parameter(k, value=list(v) if isinstance(v, tuple) else v)
                     for k, v in params.items()]
        node = cls(context=self.context, parameter_overrides=overrides)
        if name in QUIET:
            set_logger_level(node.get_logger().name, LoggingSeverity.WARN)
        self.nodes[name] = node
        if name in OWN_EXECUTOR:
            # The relay's callbacks share one mutually exclusive group and must keep up with
            # every input and pose to record them in step; under the shared multi-threaded
            # executor they fall behind and the recorded states and commands come apart (its
            # main spins it single-threaded for the same reason).
            from rclpy.executors import SingleThreadedExecutor
            executor = SingleThreadedExecutor(context=self.context)
            executor.add_node(node)
            # Spun in short rounds until close(): shutting down an executor that is inside
            # spin() races with its wait set.
            thread = threading.Thread(target=self._spin_until_closed, args=(executor,),
                                      name=f'{name}_executor', daemon=True)
            thread.start()
            self._own[name] = (executor, thread)
        else:
            self.executor.add_node(node)
        return node

    def _spin_until_closed(self, executor):
        while not self._closing.is_set() and self.context.ok():
            executor.spin_once(timeout_sec=0.1)

    def check_alive(self):
        for name, (proc, _) in self.children.items():
            if proc.poll() is not None:
                raise UmanipError(f'node {name} exited with status {proc.returncode}; see '
                                  f'{self.log_dir / (name + ".log")}')

    def stop(self, *names):
        """Stop the named child processes (default all).

        Nodes in this process stop only with :meth:`close`: one destroyed while the executor
        waits on it breaks the executor's thread, and halting the executor in between loses
        the futures of the others.
        """
        for name in names or list(self.children):
            if name not in self.children:
                continue
            proc, out = self.children.pop(name)
            if proc.poll() is None:
                proc.terminate()
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
            if out is not None:
                out.close()

    def close(self):
        self.stop()
        self._closing.set()
        self._spinner.join(timeout=5.0)
        self.executor.shutdown(timeout_sec=5.0)
        for executor, thread in self._own.values():
            thread.join(timeout=5.0)
            executor.shutdown(timeout_sec=5.0)
        for node in self.nodes.values():
            node.destroy_node()
        self.nodes.clear()
        self.watch.destroy_node()
        self.context.try_shutdown()
