#!/usr/bin/env python3
"""Benchmark the teleop relay: its added latency, and recording at 1 kHz input without loss.

The relay runs in its own process, as ``ros2 run umanip_ros teleop_relay`` would, with its
default executor; this script is the space mouse and the robot, the space mouse in a process of
its own (``--sender process``, as on the robot; ``--sender thread`` puts it beside the
receiver in this process).  The space mouse publishes ``/spacenav/twist``
at ``--rate`` (1000 Hz) for ``--duration`` s with a sequence number in ``linear.x`` (the relay
runs with scale 1, no dead band, no effective speed limit, twists in the base frame and the
poses on its plane with the tool down, so that nothing is held and its command carries the
number unchanged) and ``/lbr/state/pose`` at ``--pose-rate`` (100 Hz), and records one
demonstration meanwhile through ``~/start_demo`` / ``~/stop_demo``.

First, for ``MACHINE_CHECK_S`` (5 s), a loop that only sleeps 1 ms counts how often and how
long the machine holds it up by more than 5 ms: the floor under any latency measured after.

What is measured.  This process subscribes to both ``/spacenav/twist`` and
``/lbr/command/twist``.  For input ``i``, ``t_direct(i)`` is when the DDS layer of this process
received it (rmw ``received_timestamp``) and ``t_relay(i)`` when it received the first relayed
command carrying ``i``.  The added latency ``t_relay(i) - t_direct(i)`` is how much later a
subscriber (the robot) gets the command through the relay than straight from the space mouse:
the relay's own processing plus the one extra DDS hop, on one machine.  Both stamps are taken by
the middleware's threads, so this process's Python scheduling does not enter them.  Inputs that
never come back relayed count as lost commands (reported separately from the recording).

Zero loss of the recording: every input ``i`` appears among the bag's commands, and the bag
holds exactly the poses sent.  The relay also republishes at its 100 Hz rate, so the bag holds
more commands than inputs; the script checks that each input is there.

Run ``python scripts/benchmark_relay.py`` (``--help`` for options).  DDS stays on this machine
(``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``) in domain ``--domain-id`` (default: from the
process id).
"""

import argparse
import json
import os
from pathlib import Path
import shutil
import signal
import struct
import subprocess
import sys
import tempfile
import threading
import time

import numpy as np

SESSION = 'bench'
PROCESS_TIMEOUT_S = 30.0
#: After the last input, before ~/stop_demo: time for the relay to finish the stream.
SETTLE_S = 1.0
#: Length of the check of the machine's own stalls before the benchmark.
MACHINE_CHECK_S = 5.0


def parse_args(argv):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--rate', type=float, default=1000.0, help='input rate in Hz (1000)')
    parser.add_argument('--duration', type=float, default=10.0,
                        help='seconds of recorded input (10)')
    parser.add_argument('--pose-rate', type=float, default=100.0, help='pose rate in Hz (100)')
    parser.add_argument('--warmup', type=float, default=1.0,
                        help='seconds of input before the measurement (1)')
    parser.add_argument('--domain-id', type=int, default=None,
                        help='ROS_DOMAIN_ID (default: 1..101 from the process id)')
    parser.add_argument('--storage', default='mcap', choices=('mcap', 'sqlite3'))
    parser.add_argument('--keep', action='store_true', help='keep the recorded bag')
    parser.add_argument('--sender', default='process', choices=('process', 'thread'),
                        help='where the space mouse runs: a process of its own, as on the robot '
                             '(default), or a thread of this process, beside the receiver')
    parser.add_argument('--role', default='main', choices=('main', 'sender'),
                        help=argparse.SUPPRESS)
    parser.add_argument('--relay-pid', type=int, default=None, help=argparse.SUPPRESS)
    return parser.parse_args(argv)


def _sequence(cdr):
    """``linear.x`` of a CDR-encoded Twist: after the 4-byte encapsulation header."""
    return int(struct.unpack_from('<d', cdr, 4)[0])


class Receiver:
    """The robot and a listener beside the space mouse: collects receive times."""

    def __init__(self, node):
        from geometry_msgs.msg import Twist

        from umanip_ros.core.data.schema import COMMAND_TOPIC, SPACENAV_TWIST_TOPIC as TWIST_TOPIC

        self.direct, self.relayed = {}, {}
        # Raw subscriptions: the sequence number is read straight from the CDR bytes, which
        # keeps this process's own load (it shares the machine with the relay) down.
        node.create_subscription(Twist, TWIST_TOPIC, self._on_direct, _qos(), raw=True)
        node.create_subscription(Twist, COMMAND_TOPIC, self._on_relayed, _qos(), raw=True)

    def _on_direct(self, data, info):
        self.direct.setdefault(_sequence(data), info['received_timestamp'])

    def _on_relayed(self, data, info):
        self.relayed.setdefault(_sequence(data), info['received_timestamp'])


class Sender:
    """The space mouse and the pose source; starts and stops the demonstration."""

    def __init__(self, node):
        from geometry_msgs.msg import PoseStamped, Twist
        from std_srvs.srv import Trigger

        from umanip_ros.core.data.schema import POSE_TOPIC, SPACENAV_TWIST_TOPIC as TWIST_TOPIC

        self.node = node
        self.twist_pub = node.create_publisher(Twist, TWIST_TOPIC, _qos())
        self.pose_pub = node.create_publisher(PoseStamped, POSE_TOPIC, _qos())
        self.start = node.create_client(Trigger, '/teleop_relay/start_demo')
        self.stop = node.create_client(Trigger, '/teleop_relay/stop_demo')
        self.Twist = Twist

    def wait_ready(self):
        wait_until(lambda: self.start.service_is_ready() and self.stop.service_is_ready(),
                   'the relay\'s services')
        # Two subscribers of the input (the relay and the receiver), two of the poses (the
        # relay's hold and its bag).
        wait_until(lambda: self.twist_pub.get_subscription_count() >= 2
                   and self.pose_pub.get_subscription_count() >= 2, 'the relay\'s subscriptions')

    def call(self, client, timeout_s=PROCESS_TIMEOUT_S):
        from std_srvs.srv import Trigger
        future = client.call_async(Trigger.Request())
        deadline = time.monotonic() + timeout_s
        while not future.done():
            if time.monotonic() > deadline:
                raise TimeoutError(f'{client.srv_name}: no answer in {timeout_s} s')
            time.sleep(0.01)
        return future.result()

    def stream(self, first, n, rate, pose_every):
        """Publish inputs ``first .. first + n - 1`` at ``rate``; returns the poses sent."""
        from umanip_ros.core.data.schema import TOOL_DOWN_QUAT
        from umanip_ros.nodes import convert
        twist = self.Twist()
        poses = 0
        period = 1.0 / rate
        t0 = time.perf_counter()
        for k in range(n):
            target = t0 + k * period
            left = target - time.perf_counter()
            if left > 0:
                time.sleep(left)
            twist.linear.x = float(first + k)
            self.twist_pub.publish(twist)
            if k % pose_every == 0:
                self.pose_pub.publish(convert.array_to_pose(
                    [0.5, 0.0, 0.3, *TOOL_DOWN_QUAT], time.time_ns()))
                poses += 1
        return poses, time.perf_counter() - t0

    def run(self, args, relay_pid):
        """Warm up, record one demonstration of ``args.duration`` s of input, stop it."""
        self.wait_ready()
        pose_every = max(1, int(round(args.rate / args.pose_rate)))
        n_warm = int(args.warmup * args.rate)
        # Warm-up inputs are numbered from 10**7 up and left out of the statistics.
        self.stream(10 ** 7, n_warm, args.rate, n_warm + 1)
        reply = self.call(self.start)
        assert reply.success, reply.message
        n = int(args.duration * args.rate)
        cpu_before = cpu_seconds(relay_pid), cpu_seconds(os.getpid())
        poses, took = self.stream(1, n, args.rate, pose_every)
        result = {'n': n, 'poses': poses, 'took': took,
                  'relay_cpu': (cpu_seconds(relay_pid) - cpu_before[0]) / took,
                  'sender_cpu': (cpu_seconds(os.getpid()) - cpu_before[1]) / took}
        time.sleep(SETTLE_S)  # the last inputs and poses through the relay
        reply = self.call(self.stop)
        assert reply.success, reply.message
        return result


def _qos():
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    return QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)


def machine_stalls(seconds=MACHINE_CHECK_S, period=0.001):
    """Gaps (ms) over 5 ms in a loop that only sleeps ``period``: what the machine itself adds.

    Run before anything else starts; on a shared virtual machine a process that does nothing is
    held up now and then, and no relay can be faster than that.
    """
    gaps = []
    t = time.perf_counter()
    end = t + seconds
    while t < end:
        time.sleep(period)
        now = time.perf_counter()
        if now - t > 0.005:
            gaps.append((now - t) * 1e3)
        t = now
    return gaps


def cpu_seconds(pid):
    """User + system CPU time of a process so far (Linux /proc)."""
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def wait_until(condition, what, timeout_s=PROCESS_TIMEOUT_S):
    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > deadline:
            raise TimeoutError(f'timed out waiting for {what}')
        time.sleep(0.02)


def _sender_main(args):
    """``--role sender``: the space mouse in a process of its own; prints its result as JSON."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    rclpy.init()
    node = rclpy.create_node('benchmark_relay_sender')
    sender = Sender(node)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    done = threading.Event()

    def spin():
        while not done.is_set():
            executor.spin_once(timeout_sec=0.05)

    spinner = threading.Thread(target=spin, daemon=True)
    spinner.start()
    try:
        print(json.dumps(sender.run(args, args.relay_pid)), flush=True)
    finally:
        done.set()
        spinner.join(timeout=5.0)
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def main(argv=None):
    args = parse_args(argv)
    domain = args.domain_id if args.domain_id is not None else 1 + os.getpid() % 101
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    os.environ['ROS_DOMAIN_ID'] = str(domain)
    if args.role == 'sender':
        return _sender_main(args)
    stalls = machine_stalls()

    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from umanip_ros.core.data import bag_reader

    out = Path(tempfile.mkdtemp(prefix='umanip_bench_relay_'))
    relay = subprocess.Popen(
        [sys.executable, '-m', 'umanip_ros.nodes.teleop_relay', '--ros-args',
         '-p', f'output_dir:={out}', '-p', f'session:={SESSION}', '-p', f'storage:={args.storage}',
         '-p', 'max_linear:=1.0e12', '-p', 'dead_band:=0.0', '-p', 'input_timeout:=1.0',
         '-p', 'linear_scale:=1.0', '-p', 'twist_in_tip_frame:=false', '-p', 'plane_z:=0.3',
         '-p', 'pose_timeout:=1.0e6',
         '--log-level', 'warn'], env=os.environ.copy())
    rclpy.init()
    node = rclpy.create_node('benchmark_relay')
    receiver = Receiver(node)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    sender_proc = None
    try:
        cpu_before = cpu_seconds(os.getpid())
        t0 = time.monotonic()
        if args.sender == 'process':
            sender_proc = subprocess.Popen(
                [sys.executable, __file__, *(argv if argv is not None else sys.argv[1:]),
                 '--role', 'sender', '--relay-pid', str(relay.pid), '--domain-id', str(domain)],
                stdout=subprocess.PIPE, text=True, env=os.environ.copy())
            stdout, _ = sender_proc.communicate(
                timeout=args.warmup + args.duration + 3 * PROCESS_TIMEOUT_S)
            if sender_proc.returncode != 0:
                raise RuntimeError(f'the sender process failed (exit {sender_proc.returncode})')
            result = json.loads(stdout.strip().splitlines()[-1])
        else:
            result = Sender(node).run(args, relay.pid)
        # This process's share while the inputs streamed (set-up and settling included).
        own_cpu = (cpu_seconds(os.getpid()) - cpu_before) / (time.monotonic() - t0)
        n, poses, took, relay_cpu = (result[k] for k in ('n', 'poses', 'took', 'relay_cpu'))

        sent = np.arange(1, n + 1)
        both = [i for i in sent if i in receiver.direct and i in receiver.relayed]
        latency_us = np.array([receiver.relayed[i] - receiver.direct[i] for i in both]) / 1e3
        # How evenly the inputs arrived: a stalled sender catches up in a burst, and the relay
        # can only work through a burst one input after another.
        gaps_us = np.diff(np.sort([receiver.direct[i] for i in both])) / 1e3
        lost_commands = n - sum(1 for i in sent if i in receiver.relayed)
        streams = bag_reader.read_bag(out / SESSION / 'demo_000')
        in_bag = set(np.rint(streams.commands[:, 0]).astype(np.int64).tolist())
        missing = [int(i) for i in sent if int(i) not in in_bag]

        print(f'teleop_relay benchmark: {n} inputs at {args.rate:g} Hz over {took:.2f} s '
              f'(achieved {n / took:.0f} Hz), poses at {args.pose_rate:g} Hz, '
              f'storage {args.storage}, sender in a {args.sender} of its own, '
              f'ROS_DOMAIN_ID={domain}')
        print(f'the machine alone, before: a loop sleeping 1 ms was held up {len(stalls)} times '
              f'by more than 5 ms in {MACHINE_CHECK_S:g} s'
              + (f', longest {max(stalls):.0f} ms' if stalls else ''))
        if len(latency_us):
            print(f'added latency (relayed minus direct receive time, {len(latency_us)} inputs): '
                  f'median {np.median(latency_us):.0f} us, p90 {np.percentile(latency_us, 90):.0f}'
                  f' us, p99 {np.percentile(latency_us, 99):.0f} us, '
                  f'max {latency_us.max():.0f} us')
        if len(gaps_us):
            print(f'inputs as received here (direct): interval median '
                  f'{np.median(gaps_us):.0f} us, p1 {np.percentile(gaps_us, 1):.0f} us, '
                  f'p99 {np.percentile(gaps_us, 99):.0f} us, '
                  f'longest gap {gaps_us.max() / 1e3:.1f} ms')
        sender_cpu = (f', sender {100 * result["sender_cpu"]:.0f} %'
                      if args.sender == 'process' else '')
        print(f'CPU while streaming: relay {100 * relay_cpu:.0f} %{sender_cpu}, this process '
              f'{100 * own_cpu:.0f} % of one core ({os.cpu_count()} cores, load average '
              f'{os.getloadavg()[0]:.1f})')
        print(f'relayed commands lost on the way to the subscriber: {lost_commands}')
        print(f'recording: {len(streams.commands)} commands in the bag ({n} inputs, the rest the '
              f'100 Hz republish), inputs missing from the bag: {len(missing)}; poses sent '
              f'{poses}, in the bag {len(streams.poses)}')
        if missing:
            print(f'missing inputs (first 20): {missing[:20]}')
        ok = not missing and len(streams.poses) == poses
        print('zero loss: ' + ('yes' if ok else 'NO'))
        return 0 if ok else 1
    finally:
        if sender_proc is not None and sender_proc.poll() is None:
            sender_proc.kill()
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
        relay.send_signal(signal.SIGINT)
        try:
            relay.wait(PROCESS_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            relay.kill()
        if args.keep:
            print(f'bag kept in {out / SESSION}')
        else:
            shutil.rmtree(out, ignore_errors=True)


if __name__ == '__main__':
    sys.exit(main())
