"""``umanip demo``: the paper's experiments end to end over real ROS 2 topics, in simulation.

For each scenario the demo starts the graph (``iiwa_sim`` publishing ``/clock`` faster than real
time, ``ee_pose``, ``scripted_teacher``, ``teleop_relay`` and ``curator``, every node on sim time),
lets the scripted teacher record the demonstrations through the relay's buttons, calls
``/curator/resolve_conflicts`` on the recorded session (which trains the behavioural-cloning
policies on the curated and on the raw data), trains a mixture-density policy on the raw data, and
then drives the simulated arm with the ``policy`` node from the evaluator's start points:
``/iiwa_sim/reset`` puts the arm at a start, ``/policy/enable`` switches the policy on, and a trial
ends at the goal (success), at the first contact on ``/lbr/sim/contact`` (collision) or after
``evaluation.timeout_s`` of sim time (timeout; :mod:`umanip_ros.core.evaluation.trials`). The nodes
run as separate processes (the default: on 2 cores the only way to run faster than real time) or
all in this process on one :class:`MultiThreadedExecutor` (``--embedded``). The demo uses its own
``ROS_DOMAIN_ID`` and keeps discovery on the loopback interface, for itself and its child
processes.  The relay stays out of the evaluation graph: it would republish its (zero) command
beside the policy's.
"""

import json
import os
import random
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np

from umanip_ros.core.data import bag_reader
from umanip_ros.core.data.schema import CONTACT_TOPIC, POSE_TOPIC, SPACENAV_JOY_TOPIC
from umanip_ros.core.curation.params import CurationParams
from umanip_ros.core.errors import ConfigError, UmanipError
from umanip_ros.core.files import write_json
from umanip_ros.core.evaluation.pointmass import evaluation_starts
from umanip_ros.core.evaluation.results import (
    format_results, plot_trials, results_entry, train_mdn)
from umanip_ros.core.evaluation.trials import Trial, summarize

DEFAULT_SCENARIOS = ('one_obstacle', 'two_obstacles')
POLICIES = ('raw', 'curated', 'mdn')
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
    'policy': ('umanip_ros.nodes.policy', 'PolicyRunner'),
}
# Wall-clock bounds of waits that only a broken graph exceeds.
START_TIMEOUT_S = 60.0
CALL_TIMEOUT_S = 20.0
SETTLE_TOLERANCE_M = 0.005
EMBEDDED_SWITCH_INTERVAL_S = 0.0005
#: Nodes that get a single-threaded executor of their own in one-process mode.
OWN_EXECUTOR = ('teleop_relay',)
#: Nodes whose INFO lines would flood the console (a reset per trial): WARN and up only.
QUIET = ('iiwa_sim', 'ee_pose', 'scripted_teacher', 'teleop_relay', 'policy')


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


# ------------------------------------------------------------------------------- the graph

class Graph:
    """The nodes of one phase and the demo's own node, in this process or in child processes."""

    def __init__(self, processes, log_dir):
        import rclpy
        from rclpy.context import Context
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
        self.watch = DemoNode(self.context)
        self.executor = MultiThreadedExecutor(num_threads=4, context=self.context)
        self.executor.add_node(self.watch)
        self._spinner = threading.Thread(target=self._spin_until_closed, args=(self.executor,),
                                         name='demo_executor', daemon=True)
        self._spinner.start()

    def start(self, name, **params):
        # Everybody follows the simulator's /clock, which it owns.
        params.setdefault('use_sim_time', name != 'iiwa_sim')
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
            # executor they fell behind and the recorded states and commands came apart (its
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


def _demo_node_class():
    """The demo's node class; built on first use so that importing this module needs no rclpy."""
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PoseStamped
    from rcl_interfaces.srv import SetParameters
    from rclpy.callback_groups import ReentrantCallbackGroup
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from rclpy.qos import DurabilityPolicy, QoSProfile, qos_profile_sensor_data
    from std_msgs.msg import String
    from std_srvs.srv import SetBool, Trigger

    from umanip_ros.nodes import convert

    class _DemoNode(Node):
        """Watches the teacher, the poses and the contacts; calls the services of the graph."""

        def __init__(self, context):
            # No use_sim_time: the sim time it needs is the poses' stamps, which spares it a
            # /clock subscription (a callback every 10 ms of sim time).
            super().__init__('umanip_demo', context=context)
            self.lock = threading.Lock()
            self.status = {}
            self.xy, self.pose_s = None, -1.0
            self.trial = None
            self.trial_done = threading.Event()
            group = ReentrantCallbackGroup()
            self.create_subscription(
                String, '/scripted_teacher/status', self._on_status,
                QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL),
                callback_group=group)
            self.create_subscription(PoseStamped, POSE_TOPIC, self._on_pose,
                                     qos_profile_sensor_data, callback_group=group)
            self.create_subscription(DiagnosticArray, CONTACT_TOPIC, self._on_contact, 10,
                                     callback_group=group)
            self._service_clients = {}
            self._types = {'set_parameters': SetParameters, 'trigger': Trigger,
                           'set_bool': SetBool}
            self._group = group

        def _on_status(self, msg):
            with self.lock:
                self.status = json.loads(msg.data)

        def _on_pose(self, msg):
            xy = convert.pose_to_array(msg)[:2]
            t = convert.time_to_ns(msg.header.stamp) * 1e-9
            with self.lock:
                self.xy, self.pose_s = xy, t
                if self.trial is not None and not self.trial.done and \
                        self.trial.pose(t, xy) is not None:
                    self.trial_done.set()

        def _on_contact(self, msg):
            status = msg.status[0]
            values = {kv.key: kv.value for kv in status.values}
            if values.get('in_contact') != 'true':
                return
            t = convert.time_to_ns(msg.header.stamp) * 1e-9
            with self.lock:
                if self.trial is not None and not self.trial.done and \
                        self.trial.touch(t, status.message) is not None:
                    self.trial_done.set()

        def now_s(self):
            """The sim time: the stamp of the latest pose (s)."""
            with self.lock:
                return self.pose_s

        def client(self, kind, name):
            key = (kind, name)
            if key not in self._service_clients:
                self._service_clients[key] = self.create_client(
                    self._types[kind], name, callback_group=self._group)
            return self._service_clients[key]

        def call(self, kind, name, request, timeout_s=CALL_TIMEOUT_S):
            """Call a service and wait (wall time) for the answer; raises on no answer."""
            cli = self.client(kind, name)
            if not cli.wait_for_service(timeout_sec=START_TIMEOUT_S):
                raise UmanipError(f'service {name} did not come up in {START_TIMEOUT_S:g} s')
            future = cli.call_async(request)
            done = threading.Event()
            future.add_done_callback(lambda _f: done.set())
            if not done.wait(timeout_s):
                raise UmanipError(f'service {name} did not answer in {timeout_s:g} s')
            return future.result()

        def trigger(self, name, timeout_s=CALL_TIMEOUT_S):
            return self.call('trigger', name, Trigger.Request(), timeout_s)

        def enable(self, node, on):
            result = self.call('set_bool', f'/{node}/enable', SetBool.Request(data=bool(on)))
            if not result.success:
                raise UmanipError(f'/{node}/enable {on}: {result.message}')

        def set_parameters(self, node, **values):
            request = SetParameters.Request()
            request.parameters = [Parameter(k, value=v).to_parameter_msg()
                                  for k, v in values.items()]
            result = self.call('set_parameters', f'/{node}/set_parameters', request)
            bad = [r.reason for r in result.results if not r.successful]
            if bad:
                raise UmanipError(f'/{node}/set_parameters: {"; ".join(bad)}')

    return _DemoNode


def DemoNode(context):  # noqa: N802 - a factory that stands for the class
    return _demo_node_class()(context)


# ------------------------------------------------------------------------------- the phases

def _wait(predicate, timeout_s, what, graph, poll_s=0.05):
    deadline = time.monotonic() + timeout_s
    while True:
        value = predicate()
        if value:
            return value
        graph.check_alive()
        if time.monotonic() > deadline:
            raise UmanipError(f'{what}: nothing after {timeout_s:g} s of wall time')
        time.sleep(poll_s)


def record_and_curate(scenario, out, n_demos, params, opts, log, progress):
    """Phase 1: record the demonstrations through the relay, curate them, train the MDN."""
    tag = f'[{scenario.name}]'
    source = str(Path(scenario.source).resolve())
    graph = Graph(opts.processes, out / 'logs' / 'record')
    try:
        w = graph.watch
        graph.start('curator', data_root=str(out), bag_path='demos', output_dir='curated',
                    **_curator_params(params))
        graph.start('iiwa_sim', scenario=source, publish_clock=True,
                    real_time_factor=float(opts.record_rtf))
        graph.start('ee_pose')
        graph.start('teleop_relay', output_dir=str(out), session='demos')
        # The teacher's first button press must find the relay listening.
        if not w.client('trigger', '/teleop_relay/start_demo').wait_for_service(
                timeout_sec=START_TIMEOUT_S):
            graph.check_alive()
            raise UmanipError('teleop_relay did not come up')
        graph.start('scripted_teacher', scenario=source, demonstrations=int(n_demos))
        _wait(lambda: w.count_publishers(SPACENAV_JOY_TOPIC) and
              w.count_subscribers(SPACENAV_JOY_TOPIC) and
              w.client('trigger', '/scripted_teacher/start_demo').service_is_ready(),
              START_TIMEOUT_S, f'{tag} scripted_teacher', graph)
        # The teacher's first button press must reach the relay: give the two a moment to
        # match their endpoints after this node has seen both.
        time.sleep(1.0)
        session = out / 'demos'
        _record(w, graph, session, int(n_demos), tag, log)
        # Free the CPU for the training: the simulator would go on stepping and publishing.
        if opts.processes:
            graph.stop('scripted_teacher', 'teleop_relay', 'ee_pose', 'iiwa_sim')
        else:
            # Nodes in this process go only with their graph (see Graph.stop): a new graph
            # with a new curator.
            graph.close()
            graph = Graph(False, out / 'logs' / 'curate')
            w = graph.watch
            graph.start('curator', data_root=str(out), bag_path='demos', output_dir='curated',
                        **_curator_params(params))
        bags = bag_reader.find_bags([session])
        log(f'{tag} recorded {len(bags)} demonstration bag(s) in {session}')

        log(f'{tag} calling /curator/resolve_conflicts on {session}')
        t = time.monotonic()
        result = w.trigger('/curator/resolve_conflicts', timeout_s=1800.0)
        if not result.success:
            raise UmanipError(f'{tag} /curator/resolve_conflicts failed: {result.message}')
        summary = json.loads(result.message)
        log(f'{tag} {summary["conflict_clusters"]} conflict cluster(s), removed '
            f'{summary["removed"]} of {summary["samples"]} samples '
            f'({time.monotonic() - t:.0f} s)')
    finally:
        graph.close()

    log(f'{tag} training the mixture-density policy on the raw data')
    train_mdn(session, params, out, progress)
    models = {'raw': summary['outputs']['policy_raw'], 'curated': summary['outputs']['policy'],
              'mdn': str(out / 'policy_mdn')}
    return summary, models, len(bags)


def evaluate_policies(scenario, out, models, n_trials, opts, log):
    """Phase 2: drive the arm with the policy node, one model after the other, from each start."""
    tag = f'[{scenario.name}]'
    source = str(Path(scenario.source).resolve())
    starts = evaluation_starts(scenario, n_trials)
    evaluations, rtf = {}, {}
    for name, model in models.items():
        # A fresh graph per policy: nodes in this process cannot be swapped under a spinning
        # executor, and the sim's clock starts again at 0 for everybody.
        graph = Graph(opts.processes, out / 'logs' / f'evaluate_{name}')
        try:
            w = graph.watch
            graph.start('iiwa_sim', scenario=source, publish_clock=True,
                        real_time_factor=float(opts.eval_rtf))
            graph.start('ee_pose')
            graph.start('policy', model_path=model, enabled=False)
            _wait(lambda: w.client('set_bool', '/policy/enable').service_is_ready(),
                  START_TIMEOUT_S, f'{tag} /policy/enable', graph)
            trials = []
            wall0, sim0 = time.monotonic(), w.now_s()
            for k, start in enumerate(starts):
                trial = _run_trial(w, graph, scenario, start, tag)
                trials.append(trial)
                extra = f' ({trial.contact})' if trial.contact else ''
                log(f'{tag} {name:8s} trial {k + 1:2d}/{len(starts)}: {trial.outcome:9s} '
                    f'after {trial.duration_s:5.1f} s{extra}')
            rtf[name] = (w.now_s() - sim0) / max(time.monotonic() - wall0, 1e-9)
        finally:
            graph.close()
        evaluations[name] = r = summarize(scenario, trials)
        log(f'{tag} {name}: {r.successes}/{r.trials} successes, {r.collisions} collisions, '
            f'{r.timeouts} timeouts (sim time / wall time {rtf[name]:.1f})')
    return evaluations, rtf


def _run_trial(w, graph, scenario, start, tag):
    w.enable('policy', False)
    w.set_parameters('iiwa_sim', start_xy=[float(start[0]), float(start[1])])
    result = w.trigger('/iiwa_sim/reset')
    if not result.success:
        raise UmanipError(f'{tag} /iiwa_sim/reset: {result.message}')
    reset_s = w.now_s()

    def settled():
        with w.lock:
            return w.xy is not None and w.pose_s > reset_s and \
                np.linalg.norm(w.xy - start) <= SETTLE_TOLERANCE_M

    _wait(settled, CALL_TIMEOUT_S, f'{tag} the arm at the start {np.round(start, 4)}', graph,
          poll_s=0.005)
    with w.lock:
        trial = Trial(scenario, start, w.pose_s)
        w.trial = trial
        w.trial_done.clear()
    w.enable('policy', True)
    # Bounded in wall time only against a stopped clock; the trial's own timeout is sim time.
    deadline = time.monotonic() + 600.0
    while not w.trial_done.wait(0.1):
        graph.check_alive()
        with w.lock:
            if trial.tick(w.pose_s) is not None:
                break
        if time.monotonic() > deadline:
            raise UmanipError(f'{tag} a trial has not ended after 600 s of wall time; is '
                              '/clock running?')
    w.enable('policy', False)
    with w.lock:
        w.trial = None
    return trial


def _bags(session):
    return sorted(p.name for p in session.glob('demo_*') if (p / 'metadata.yaml').is_file())


def _record(w, graph, session, n_demos, tag, log):
    """Have the teacher demonstrate until the relay has recorded ``n_demos`` bags."""
    t0, attempts = time.monotonic(), 0
    while len(_bags(session)) < n_demos:
        attempts += 1
        if attempts > 2 * n_demos:
            raise UmanipError(f'{tag} only {len(_bags(session))} of {n_demos} demonstrations '
                              f'recorded after {attempts - 1} attempts; see the logs')
        before = _bags(session)
        with w.lock:
            finished = w.status.get('completed', 0) + w.status.get('failed', 0)
        result = w.trigger('/scripted_teacher/start_demo')
        if not result.success:
            raise UmanipError(f'{tag} /scripted_teacher/start_demo: {result.message}')

        def finished_now():
            with w.lock:
                st = dict(w.status)
            done = st.get('completed', 0) + st.get('failed', 0) > finished
            return st if done and st.get('state') in ('done', 'failed') else None

        status = _wait(finished_now, 120.0, f'{tag} demonstration {len(before) + 1}', graph)
        # The relay writes the bag when the stop press arrives, a moment after the teacher.
        try:
            _wait(lambda: len(_bags(session)) > len(before), 10.0, 'bag', graph)
        except UmanipError:
            pass
        new = sorted(set(_bags(session)) - set(before))
        if status['state'] != 'done' or not new:
            log(f'{tag} demonstration {status["index"]} ({status["route"]}, {status["state"]}) '
                'was not recorded; the teacher demonstrates again')
            continue
        log(f'{tag} demonstration {len(before) + 1}/{n_demos}: route {status["route"]}, '
            f'{new[0]} (sim time {w.now_s():.1f} s, wall {time.monotonic() - t0:.0f} s)')


def _curator_params(params):
    return {k: (list(v) if isinstance(v, (list, tuple)) else v)
            for k, v in params.to_dict().items()}


# ------------------------------------------------------------------------------- the run

def run(scenarios, out, n_demos=None, n_trials=None, params=None, processes=True,
        domain_id=None, record_rtf=4.0, eval_rtf=0.0, log=print, progress=None):
    """Run the demo on ``scenarios`` (Scenario objects); returns the ``results.json`` dict."""
    params = params or CurationParams()
    domain = set_ros_environment(domain_id)
    opts = _Options(processes=processes, record_rtf=record_rtf, eval_rtf=eval_rtf)
    out = Path(out)
    results = {'mode': 'ros graph, ' + ('separate processes' if processes else 'one process'),
               'domain_id': domain, 'parameters': params.to_dict(), 'scenarios': {}}
    log(f'ROS_DOMAIN_ID={domain}, ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST; nodes in '
        f'{"separate processes" if processes else "this process"}')
    if not processes:
        log('note: in one process the nodes share one interpreter lock; measured on a 2-core '
            'machine with the defaults (recording x4, trials unpaced), the pose stream fell '
            'behind and the results came out worse than with processes (docs/demo.md); this run: '
            f'recording x{record_rtf:g}, trials '
            f'{"unpaced" if eval_rtf <= 0 else f"x{eval_rtf:g}"} (--record-rtf, --eval-rtf)')
    t_all = time.monotonic()
    for sc in scenarios:
        t = time.monotonic()
        sc_out = out / sc.name
        sc_out.mkdir(parents=True, exist_ok=True)
        demos = sc.demonstrations if n_demos is None else int(n_demos)
        summary, models, n_bags = record_and_curate(sc, sc_out, demos, params, opts, log,
                                                    progress)
        t_record = time.monotonic() - t
        evaluations, rtf = evaluate_policies(sc, sc_out, models, n_trials, opts, log)
        plot = plot_trials(sc_out / 'trials.png', sc, evaluations)
        results['scenarios'][sc.name] = results_entry(
            sc, summary, n_bags, evaluations,
            real_time_factor={'evaluation': {k: round(v, 2) for k, v in rtf.items()}},
            outputs={'demos': str(sc_out / 'demos'), 'curated': summary['output_dir'],
                     'plots': summary['outputs'].get('plots', []),
                     'trials_plot': str(plot), 'models': models},
            duration_s={'record_and_curate': round(t_record, 1),
                        'total': round(time.monotonic() - t, 1)})
        write_json(out / 'results.json', results)
    results['duration_s'] = round(time.monotonic() - t_all, 1)
    write_json(out / 'results.json', results)
    return results


class _Options:
    def __init__(self, **kwargs):
        self.__dict__.update(kwargs)


__all__ = ['run', 'set_ros_environment', 'format_results', 'POLICIES',
           'DEFAULT_SCENARIOS']
