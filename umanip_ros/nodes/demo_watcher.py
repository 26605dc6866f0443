"""The demo's own node: it watches the teacher, the poses and the contacts, and calls services.

``umanip demo`` (:mod:`umanip_ros.demo`) drives the graph through it: the scripted teacher's
and the coach's ``~/status``, the latest pose (whose stamp is the demo's sim time) and the
contact reports come in here, and they end the
:class:`umanip_ros.core.evaluation.trials.Trial` in progress; the services of the other nodes
are called from here and waited for in wall time.  The poses and the contacts have a thread of
their own (:mod:`umanip_ros.nodes.input_thread`): a pose arrives every 10 ms of sim time, and an
executor round for each would take the CPU from the simulator the trials wait for.
"""

import json
import threading

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from rcl_interfaces.srv import SetParameters
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data
from std_msgs.msg import String
from std_srvs.srv import SetBool, Trigger

from umanip_ros.core.data.schema import CONTACT_TOPIC, POSE_TOPIC
from umanip_ros.core.errors import UmanipError
from umanip_ros.nodes import convert, wire
from umanip_ros.nodes.input_thread import InputThread
from umanip_ros.nodes.qos import LATCHED

NODE_NAME = 'umanip_demo'
TEACHER_STATUS_TOPIC = '/scripted_teacher/status'
COACH_STATUS_TOPIC = '/coach/status'
SERVICE_TYPES = {'set_parameters': SetParameters, 'trigger': Trigger, 'set_bool': SetBool}


class DemoWatcher(Node):
    """The ``umanip_demo`` node; :attr:`status`, :attr:`xy` and :attr:`pose_s` under :attr:`lock`.

    Parameters
    ----------
    context : rclpy.Context
    start_timeout_s, call_timeout_s : float
        Wall-clock bounds for a service to come up and to answer.
    """

    def __init__(self, context, start_timeout_s=60.0, call_timeout_s=20.0):
        # No use_sim_time: the sim time it needs is the poses' stamps, which spares it a
        # /clock subscription (a callback every 10 ms of sim time).
        super().__init__(NODE_NAME, context=context)
        self.start_timeout_s, self.call_timeout_s = start_timeout_s, call_timeout_s
        self.lock = threading.Lock()
        self.status = {}
        self.coach = {}     # the coach's latest ~/status
        self.xy, self.pose_s = None, -1.0
        self.trial = None
        self.trial_done = threading.Event()
        self._group = ReentrantCallbackGroup()
        self._service_clients = {}
        self.create_subscription(String, TEACHER_STATUS_TOPIC, self._on_status, LATCHED,
                                 callback_group=self._group)
        self.create_subscription(String, COACH_STATUS_TOPIC, self._on_coach, LATCHED,
                                 callback_group=self._group)
        self._input = InputThread(self, name='umanip_demo-input')
        self._input.subscribe(PoseStamped, POSE_TOPIC, self._on_pose, qos_profile_sensor_data,
                              raw=True)
        self._input.subscribe(DiagnosticArray, CONTACT_TOPIC, self._on_contact, 10)
        self._input.start()

    def _on_status(self, msg):
        with self.lock:
            self.status = json.loads(msg.data)

    def _on_coach(self, msg):
        with self.lock:
            self.coach = json.loads(msg.data)

    def _on_pose(self, data):
        # As bytes: the stamp and the position without a message object, 100 per sim second.
        xy = np.array(wire.pose_stamped_from_bytes(data)[0][:2])
        t = wire.stamp_ns_from_bytes(data) * 1e-9
        with self.lock:
            self.xy, self.pose_s = xy, t
            self._end_trial_if(lambda trial: trial.pose(t, xy))

    def _on_contact(self, msg):
        contacts = convert.diagnostics_to_contacts(msg)
        if contacts:
            t = convert.time_to_ns(msg.header.stamp) * 1e-9
            with self.lock:
                self._end_trial_if(lambda trial: trial.touch(t, convert.describe_contacts(
                    contacts)))

    def _end_trial_if(self, update):
        if self.trial is not None and not self.trial.done and update(self.trial) is not None:
            self.trial_done.set()

    def now_s(self):
        """The sim time: the stamp of the latest pose (s)."""
        with self.lock:
            return self.pose_s

    def client(self, kind, name):
        """The client of service ``name`` of ``kind`` (a key of :data:`SERVICE_TYPES`)."""
        if (kind, name) not in self._service_clients:
            self._service_clients[kind, name] = self.create_client(SERVICE_TYPES[kind], name,
                                                                   callback_group=self._group)
        return self._service_clients[kind, name]

    def call(self, kind, name, request, timeout_s=None):
        """Call a service and wait (wall time) for the answer; raises on no answer."""
        cli = self.client(kind, name)
        if not cli.wait_for_service(timeout_sec=self.start_timeout_s):
            raise UmanipError(f'service {name} did not come up in {self.start_timeout_s:g} s')
        timeout_s = self.call_timeout_s if timeout_s is None else timeout_s
        future = cli.call_async(request)
        done = threading.Event()
        future.add_done_callback(lambda _f: done.set())
        if not done.wait(timeout_s):
            raise UmanipError(f'service {name} did not answer in {timeout_s:g} s')
        return future.result()

    def trigger(self, name, timeout_s=None):
        return self.call('trigger', name, Trigger.Request(), timeout_s)

    def enable(self, node, on):
        result = self.call('set_bool', f'/{node}/enable', SetBool.Request(data=bool(on)))
        if not result.success:
            raise UmanipError(f'/{node}/enable {on}: {result.message}')

    def set_parameters(self, node, **values):
        request = SetParameters.Request(parameters=[
            Parameter(k, value=v).to_parameter_msg() for k, v in values.items()])
        result = self.call('set_parameters', f'/{node}/set_parameters', request)
        bad = [r.reason for r in result.results if not r.successful]
        if bad:
            raise UmanipError(f'/{node}/set_parameters: {"; ".join(bad)}')

    def destroy_node(self):
        self._input.stop()
        return super().destroy_node()
