#!/usr/bin/env python3
"""Benchmark: the simulator's real-time factor, alone and as the ``iiwa_sim`` node.

1. Core: :class:`umanip_ros.core.robot.world.IiwaWorld` stepped in a loop with a changing twist
   (one controller update and five 2 ms physics steps per 10 ms period): sim time / wall time.
2. Node: ``iiwa_sim`` in its own process with ``publish_clock:=true real_time_factor:=0.0`` (as
   fast as it can), alone and then with ``ee_pose`` on sim time beside it; this script listens
   to ``/clock`` and ``/lbr/joint_states`` for a while and reports the achieved sim time / wall
   time and the rates that arrived.  On a 2-core machine the listener and ``ee_pose`` take CPU
   from the simulator, so the second number is lower; other load on the machine lowers both.

DDS stays on this machine (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``) on ``--domain-id``
(default: ``ROS_DOMAIN_ID``, else 77).

Usage: ``python scripts/benchmark_sim.py [--scenario one_obstacle] [--seconds 5] [--json FILE]``
"""

import argparse
import json
import os
import subprocess
import sys
import time


def core_rtf(scenario, cycles):
    import numpy as np

    from umanip_ros.core.robot.world import IiwaWorld
    with IiwaWorld.from_scenario(scenario) as sim:
        heading = np.linspace(0.0, 2.0 * np.pi, cycles)
        t0 = time.perf_counter()
        for k in range(cycles):
            sim.set_twist([0.03 * np.cos(heading[k]), 0.03 * np.sin(heading[k]), 0, 0, 0, 0])
            sim.step()
        wall = time.perf_counter() - t0
        return {'sim_s': round(sim.time, 3), 'wall_s': round(wall, 3),
                'real_time_factor': round(sim.time / wall, 1)}


def _cpu_s(pid):
    """CPU seconds (user + system, all threads) that process ``pid`` has used so far."""
    fields = open(f'/proc/{pid}/stat').read().rpartition(')')[2].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def node_rtf(scenario, seconds, with_ee_pose):
    import rclpy
    from rclpy.context import Context
    from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, qos_profile_sensor_data, ReliabilityPolicy
    from rclpy.serialization import deserialize_message
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState

    from umanip_ros.core.data.schema import CLOCK_TOPIC, JOINT_STATE_TOPIC
    from umanip_ros.nodes.input_thread import NotByTheExecutor, take_waiting

    nodes = [('umanip_ros.nodes.iiwa_sim', ['-p', f'scenario:={scenario}',
                                            '-p', 'publish_clock:=true',
                                            '-p', 'real_time_factor:=0.0'])]
    if with_ee_pose:
        # As the demo runs it: ee_pose stamps poses with the joint states' stamps, no clock.
        nodes.append(('umanip_ros.nodes.ee_pose', []))
    procs = [subprocess.Popen([sys.executable, '-m', module, '--ros-args', *args],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                              env=os.environ.copy())
             for module, args in nodes]
    context = Context()
    rclpy.init(context=context)
    node = Node('benchmark_sim', context=context)
    # The listener takes the serialized messages straight off a wait set of its own (no executor,
    # no deserialisation but of the clocks it needs), so that it takes as little CPU from the
    # simulator as it can; /clock as every sim-time node subscribes it, best effort.
    subs = [node.create_subscription(msg_type, topic, lambda msg: None, qos, raw=True,
                                     callback_group=NotByTheExecutor())
            for msg_type, topic, qos in (
                (Clock, CLOCK_TOPIC, QoSProfile(depth=10,
                                                reliability=ReliabilityPolicy.BEST_EFFORT)),
                (JointState, JOINT_STATE_TOPIC, qos_profile_sensor_data))]
    wait_set = _rclpy.WaitSet(2, 0, 0, 0, 0, 0, context.handle)
    counts, first, last = [0, 0], None, None

    def listen(until):
        nonlocal first, last
        while time.monotonic() < until:
            wait_set.clear_entities()
            for sub in subs:
                wait_set.add_subscription(sub.handle)
            wait_set.wait(100_000_000)
            for i, sub in enumerate(subs):
                data = take_waiting(sub)
                while data is not None:
                    counts[i] += 1
                    if i == 0:
                        last = (time.perf_counter(), data)
                        first = first or last
                    data = take_waiting(sub)

    def sim_s(clock):
        c = deserialize_message(clock[1], Clock).clock
        return c.sec + c.nanosec * 1e-9

    try:
        deadline = time.monotonic() + 30.0
        while not all(counts) and time.monotonic() < deadline:
            listen(time.monotonic() + 0.1)
        if not all(counts):
            raise RuntimeError('no /clock or /lbr/joint_states from iiwa_sim within 30 s')
        counts[:], first = [0, 0], None
        cpu0 = [_cpu_s(p.pid) for p in procs] + [time.process_time()]
        listen(time.monotonic() + seconds)
        cpu1 = [_cpu_s(p.pid) for p in procs] + [time.process_time()]
        (w0, s0), (w1, s1) = (first[0], sim_s(first)), (last[0], sim_s(last))
    finally:
        node.destroy_node()
        context.try_shutdown()
        for p in procs:
            p.terminate()
        for p in procs:
            p.wait(timeout=10)
    names = [module.rsplit('.', 1)[-1] for module, _ in nodes] + ['listener']
    return {'sim_s': round(s1 - s0, 2), 'wall_s': round(w1 - w0, 2),
            'real_time_factor': round((s1 - s0) / (w1 - w0), 1),
            'clock_msgs_per_wall_s': round(counts[0] / (w1 - w0)),
            'joint_states_per_sim_s': round(counts[1] / (s1 - s0), 1),
            # CPU seconds each process spent per simulated second: what the factor would be on
            # an idle machine follows from these, whatever else ran meanwhile.
            'cpu_s_per_sim_s': {n: round((b - a) / (s1 - s0), 4)
                                for n, a, b in zip(names, cpu0, cpu1)}}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--scenario', default='one_obstacle')
    parser.add_argument('--cycles', type=int, default=3000, help='core: control periods')
    parser.add_argument('--seconds', type=float, default=5.0, help='node: wall time to measure')
    parser.add_argument('--domain-id', type=int,
                        default=int(os.environ.get('ROS_DOMAIN_ID', '77')))
    parser.add_argument('--json', help='also write the results to this file')
    args = parser.parse_args(argv)
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    os.environ['ROS_DOMAIN_ID'] = str(args.domain_id)

    results = {'core': core_rtf(args.scenario, args.cycles)}
    core = results['core']
    print(f"core IiwaWorld: {core['sim_s']} s simulated in {core['wall_s']} s -> real-time factor "
          f"{core['real_time_factor']}", flush=True)
    for key, with_ee_pose in (('node', False), ('node_with_ee_pose', True)):
        results[key] = n = node_rtf(args.scenario, args.seconds, with_ee_pose)
        cpu = ', '.join(f'{name} {c * 1e3:.1f}' for name, c in n['cpu_s_per_sim_s'].items())
        print(f"iiwa_sim node, real_time_factor=0{' + ee_pose' if with_ee_pose else ''}: "
              f"{n['sim_s']} s of /clock in {n['wall_s']} s -> real-time factor "
              f"{n['real_time_factor']} ({n['clock_msgs_per_wall_s']} /clock per wall second, "
              f"{n['joint_states_per_sim_s']} joint states received per sim second; CPU ms per "
              f"sim second: {cpu})", flush=True)
    if args.json:
        with open(args.json, 'w') as f:
            json.dump(results, f, indent=2)
    return 0


if __name__ == '__main__':
    sys.exit(main())
