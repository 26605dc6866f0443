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
import threading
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


def node_rtf(scenario, seconds, with_ee_pose):
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, qos_profile_sensor_data
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState

    from umanip_ros.core.data.schema import CLOCK_TOPIC, JOINT_STATE_TOPIC

    nodes = [('umanip_ros.nodes.iiwa_sim', ['-p', f'scenario:={scenario}',
                                            '-p', 'publish_clock:=true',
                                            '-p', 'real_time_factor:=0.0'])]
    if with_ee_pose:
        nodes.append(('umanip_ros.nodes.ee_pose', ['-p', 'use_sim_time:=true']))
    procs = [subprocess.Popen([sys.executable, '-m', module, '--ros-args', *args],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                              env=os.environ.copy())
             for module, args in nodes]
    context = Context()
    rclpy.init(context=context)
    node = Node('benchmark_sim', context=context)
    lock = threading.Lock()
    clocks, states = [], []

    def on_clock(msg):
        with lock:
            clocks.append((time.perf_counter(), msg.clock.sec + msg.clock.nanosec * 1e-9))

    def on_state(msg):
        with lock:
            states.append(time.perf_counter())

    node.create_subscription(Clock, CLOCK_TOPIC, on_clock, QoSProfile(depth=10))
    node.create_subscription(JointState, JOINT_STATE_TOPIC, on_state,
                             qos_profile_sensor_data)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    try:
        deadline = time.monotonic() + 30.0
        while not (clocks and states) and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
        if not (clocks and states):
            raise RuntimeError('no /clock or /lbr/joint_states from iiwa_sim within 30 s')
        with lock:
            clocks.clear()
            states.clear()
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.1)
        with lock:
            (w0, s0), (w1, s1) = clocks[0], clocks[-1]
            n_clocks, n_states = len(clocks), len(states)
    finally:
        executor.shutdown()
        node.destroy_node()
        context.try_shutdown()
        for p in procs:
            p.terminate()
        for p in procs:
            p.wait(timeout=10)
    return {'sim_s': round(s1 - s0, 2), 'wall_s': round(w1 - w0, 2),
            'real_time_factor': round((s1 - s0) / (w1 - w0), 1),
            'clock_msgs_per_wall_s': round(n_clocks / (w1 - w0)),
            'joint_states_per_sim_s': round(n_states / (s1 - s0), 1)}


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
        print(f"iiwa_sim node, real_time_factor=0{' + ee_pose' if with_ee_pose else ''}: "
              f"{n['sim_s']} s of /clock in {n['wall_s']} s -> real-time factor "
              f"{n['real_time_factor']} ({n['clock_msgs_per_wall_s']} /clock per wall second, "
              f"{n['joint_states_per_sim_s']} joint states received per sim second)", flush=True)
    if args.json:
        with open(args.json, 'w') as f:
            json.dump(results, f, indent=2)
    return 0


if __name__ == '__main__':
    sys.exit(main())
