#!/usr/bin/env python3
"""Benchmark the teleop relay against a bare rclpy echo: added latency, loss at 1 kHz, CPU.

Two targets run in turn, ``--rounds`` times each (echo, relay, echo, relay, ...: the machine's
stalls fall on both alike), each in its own process under the same space mouse: a
bare rclpy echo (one subscription of ``/spacenav/twist`` that republishes each message on
``/lbr/command/twist``, spun by ``rclpy.spin``, nothing else: what the machine and rclpy cost
on their own), then ``teleop_relay`` as ``ros2 run umanip_ros teleop_relay`` would run it,
recording one demonstration a round through ``~/start_demo`` / ``~/stop_demo``.  Both use the
relay's QoS.  The space mouse runs in a process of its own (``--sender process``, as on the
robot; ``--sender thread`` puts it beside the receiver in this process); it publishes
``/spacenav/twist`` at ``--rate`` (1000 Hz) for ``--duration`` s in all with a sequence number in
``linear.x`` (the relay runs with scale 1, no dead band, no effective speed limit, twists in the
base frame and the poses on its plane with the tool down, so that nothing is held and its
command carries the number unchanged) and ``/lbr/state/pose`` at ``--pose-rate`` (100 Hz).

Each round streams ``--duration / --rounds`` s (10 s by default, about a demonstration's
length, so that a cost that grows over a recording shows).

First, for ``MACHINE_CHECK_S`` (5 s), a loop that only sleeps 1 ms counts how often and how
long the machine holds it up by more than 5 ms: the floor under any latency measured after.
At the end it prints how fast the machine was (``scripts/machine.py``: a fixed workload timed at
the start and at the end, and the hypervisor's share of the CPU time in between).

What is measured.  This process subscribes to both ``/spacenav/twist`` and
``/lbr/command/twist``.  For input ``i``, ``t_direct(i)`` is when the DDS layer of this process
received it (rmw ``received_timestamp``) and ``t_relay(i)`` when it received the first command
carrying ``i``.  The added latency ``t_relay(i) - t_direct(i)`` is how much later a subscriber
(the robot) gets the command through the target than straight from the space mouse: its own
processing plus the one extra DDS hop, on one machine.  Both stamps are taken by the
middleware's threads, so this process's Python scheduling does not enter them.  Inputs that
never come back count as lost commands.  CPU is the target's user + system time while the
inputs stream, as a share of one core.

Zero loss of the recording: every input ``i`` appears among the bag's commands, and the bag
holds exactly the poses sent.  The relay also republishes at its 100 Hz rate, so the bag holds
more commands than inputs; the script checks that each input is there.

The targets: relay p99 <= ``P99_RATIO`` (1.2) x echo p99, zero loss at 1 kHz (commands and
recording), relay CPU <= ``RELAY_CPU`` (30 %) of a core.  Exit status 0 when all are met.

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

from machine import Machine

SESSION = 'bench'
PROCESS_TIMEOUT_S = 30.0
#: After the last input, before ~/stop_demo: time for the relay to finish the stream.
SETTLE_S = 1.0
#: Length of the check of the machine's own stalls before the benchmark.
MACHINE_CHECK_S = 5.0
#: The targets: relay p99 at most this times the echo's, relay CPU at most this share of a core.
P99_RATIO = 1.2
RELAY_CPU = 0.30
TARGETS = ('echo', 'relay')


def parse_args(argv):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--rate', type=float, default=1000.0, help='input rate in Hz (1000)')
    parser.add_argument('--duration', type=float, default=30.0,
                        help='seconds of input through each target, all rounds together (30: '
                             'rounds of 10 s, a demonstration\'s length)')
    parser.add_argument('--rounds', type=int, default=3,
                        help='rounds of echo then relay, each streaming duration / rounds (3)')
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
    parser.add_argument('--role', default='main', choices=('main', 'sender', 'echo'),
                        help=argparse.SUPPRESS)
    parser.add_argument('--target', default='relay', choices=TARGETS, help=argparse.SUPPRESS)
    parser.add_argument('--target-pid', type=int, default=None, help=argparse.SUPPRESS)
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

    def reset(self):
        """Forget what was received (a new target, the same sequence numbers)."""
        self.direct, self.relayed = {}, {}

    def _on_direct(self, data, info):
        self.direct.setdefault(_sequence(data), info['received_timestamp'])

    def _on_relayed(self, data, info):
        self.relayed.setdefault(_sequence(data), info['received_timestamp'])


class Sender:
    """The space mouse and the pose source; starts and stops the relay's demonstration."""

    def __init__(self, node, target):
        from geometry_msgs.msg import PoseStamped, Twist
        from std_srvs.srv import Trigger

        from umanip_ros.core.data.schema import POSE_TOPIC, SPACENAV_TWIST_TOPIC as TWIST_TOPIC

        self.node = node
        self.twist_pub = node.create_publisher(Twist, TWIST_TOPIC, _qos())
        self.pose_pub = node.create_publisher(PoseStamped, POSE_TOPIC, _qos())
        self.start = node.create_client(Trigger, '/teleop_relay/start_demo')
        self.stop = node.create_client(Trigger, '/teleop_relay/stop_demo')
        self.Twist = Twist
        self.records = target == 'relay'

    def wait_ready(self):
        if self.records:
            wait_until(lambda: self.start.service_is_ready() and self.stop.service_is_ready(),
                       'the relay\'s services')
        # Two subscribers of the input (the target and the receiver); the relay has one of the
        # poses (for its hold and its bag), the echo none.
        wait_until(lambda: self.twist_pub.get_subscription_count() >= 2
                   and self.pose_pub.get_subscription_count() >= self.records,
                   'the target\'s subscriptions')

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

    def run(self, args, target_pid):
        """Warm up, stream ``args.duration`` s of input (the relay records them), settle."""
        self.wait_ready()
        pose_every = max(1, int(round(args.rate / args.pose_rate)))
        n_warm = int(args.warmup * args.rate)
        # Warm-up inputs are numbered from 10**7 up and left out of the statistics.
        self.stream(10 ** 7, n_warm, args.rate, n_warm + 1)
        if self.records:
            reply = self.call(self.start)
            assert reply.success, reply.message
        n = int(args.duration * args.rate)
        cpu_before = cpu_seconds(target_pid), cpu_seconds(os.getpid())
        poses, took = self.stream(1, n, args.rate, pose_every)
        result = {'n': n, 'poses': poses, 'took': took,
                  'target_cpu': (cpu_seconds(target_pid) - cpu_before[0]) / took,
                  'sender_cpu': (cpu_seconds(os.getpid()) - cpu_before[1]) / took}
        time.sleep(SETTLE_S)  # the last inputs and poses through the target
        if self.records:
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
    sender = Sender(node, args.target)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    done = threading.Event()

    def spin():
        while not done.is_set():
            executor.spin_once(timeout_sec=0.05)

    spinner = threading.Thread(target=spin, daemon=True)
    spinner.start()
    try:
        print(json.dumps(sender.run(args, args.target_pid)), flush=True)
    finally:
        done.set()
        spinner.join(timeout=5.0)
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def _echo_main():
    """``--role echo``: the bare rclpy echo, with the relay's QoS."""
    import rclpy
    from geometry_msgs.msg import Twist

    from umanip_ros.core.data.schema import COMMAND_TOPIC, SPACENAV_TWIST_TOPIC as TWIST_TOPIC
    from umanip_ros.nodes.teleop_relay import COMMAND_QOS, INPUT_QOS
    rclpy.init()
    node = rclpy.create_node('benchmark_relay_echo')
    pub = node.create_publisher(Twist, COMMAND_TOPIC, COMMAND_QOS)
    node.create_subscription(Twist, TWIST_TOPIC, pub.publish, INPUT_QOS)
    try:
        rclpy.spin(node)
    except KeyboardInterrupt:
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def _start_target(target, args, out):
    """The echo or the relay, in a process of its own."""
    if target == 'echo':
        cmd = [sys.executable, __file__, '--role', 'echo', '--domain-id',
               os.environ['ROS_DOMAIN_ID']]
    else:
        cmd = [sys.executable, '-m', 'umanip_ros.nodes.teleop_relay', '--ros-args',
               '-p', f'output_dir:={out}', '-p', f'session:={SESSION}',
               '-p', f'storage:={args.storage}', '-p', 'max_linear:=1.0e12',
               '-p', 'dead_band:=0.0', '-p', 'input_timeout:=1.0', '-p', 'linear_scale:=1.0',
               '-p', 'twist_in_tip_frame:=false', '-p', 'plane_z:=0.3',
               '-p', 'pose_timeout:=1.0e6', '--log-level', 'warn']
    return subprocess.Popen(cmd, env=os.environ.copy())


def _stop(proc):
    proc.send_signal(signal.SIGINT)
    try:
        proc.wait(PROCESS_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        proc.kill()


def measure(target, args, argv, node, receiver, out):
    """Stream one round's inputs through ``target``; returns its statistics."""
    from umanip_ros.core.data.schema import COMMAND_TOPIC
    proc = _start_target(target, args, out)
    try:
        wait_until(lambda: node.count_publishers(COMMAND_TOPIC) >= 1, f'the {target}')
        receiver.reset()
        if args.sender == 'process':
            sender = subprocess.Popen(
                [sys.executable, __file__, *argv, '--duration', str(args.duration),
                 '--role', 'sender', '--target', target, '--target-pid', str(proc.pid),
                 '--domain-id', os.environ['ROS_DOMAIN_ID']],
                stdout=subprocess.PIPE, text=True, env=os.environ.copy())
            try:
                stdout, _ = sender.communicate(
                    timeout=args.warmup + args.duration + 3 * PROCESS_TIMEOUT_S)
            finally:
                if sender.poll() is None:
                    sender.kill()
            if sender.returncode != 0:
                raise RuntimeError(f'the sender process failed (exit {sender.returncode})')
            result = json.loads(stdout.strip().splitlines()[-1])
        else:
            result = Sender(node, target).run(args, proc.pid)
    finally:
        _stop(proc)
    n = result['n']
    sent = range(1, n + 1)
    both = [i for i in sent if i in receiver.direct and i in receiver.relayed]
    result['latency_us'] = np.array(
        [receiver.relayed[i] - receiver.direct[i] for i in both]) / 1e3
    # How evenly the inputs arrived: a stalled sender catches up in a burst, and the target
    # can only work through a burst one input after another.
    result['gaps_us'] = np.diff(np.sort([receiver.direct[i] for i in both])) / 1e3
    result['lost'] = n - sum(1 for i in sent if i in receiver.relayed)
    return result


def pooled(rounds):
    """The rounds of one target as one: counts added, samples joined, CPU over all the time."""
    took = sum(r['took'] for r in rounds)
    return {'n': sum(r['n'] for r in rounds), 'poses': sum(r['poses'] for r in rounds),
            'took': took, 'lost': sum(r['lost'] for r in rounds),
            'latency_us': np.concatenate([r['latency_us'] for r in rounds]),
            'gaps_us': np.concatenate([r['gaps_us'] for r in rounds]),
            **{k: sum(r[k] * r['took'] for r in rounds) / took
               for k in ('target_cpu', 'sender_cpu')}}


def missing_from_bags(relay_rounds, bags):
    """Inputs of each relay round missing from its bag, and the poses sent and in the bags."""
    from umanip_ros.core.data import bag_reader
    missing, poses = [], 0
    for k, (r, bag) in enumerate(zip(relay_rounds, bags)):
        streams = bag_reader.read_bag(bag)
        in_bag = set(np.rint(streams.commands[:, 0]).astype(np.int64).tolist())
        missing += [(k + 1, i) for i in range(1, r['n'] + 1) if i not in in_bag]
        poses += len(streams.poses)
    return missing, poses


def _ms(values_us, q):
    return np.percentile(values_us, q) / 1e3 if len(values_us) else float('nan')


def report(args, domain, stalls, results, bags, machine):
    """Print the comparison; returns whether every target is met."""
    echo, relay = pooled(results['echo']), pooled(results['relay'])
    n = relay['n']
    print(f'teleop_relay benchmark: {n} inputs at {args.rate:g} Hz through each target in '
          f'{args.rounds} rounds (achieved {n / relay["took"]:.0f} Hz), poses at '
          f'{args.pose_rate:g} Hz, storage {args.storage}, sender in a {args.sender} of its '
          f'own, ROS_DOMAIN_ID={domain}')
    print(f'the machine alone, before: a loop sleeping 1 ms was held up {len(stalls)} times '
          f'by more than 5 ms in {MACHINE_CHECK_S:g} s'
          + (f', longest {max(stalls):.0f} ms' if stalls else ''))
    quantiles = (('median', 50), ('p90', 90), ('p99', 99), ('p99.9', 99.9), ('max', 100))
    print(f'added latency (ms)  {"".join(f"{name:>8s}" for name, _ in quantiles)}'
          f'{"lost":>7s}{"CPU":>7s}{"sender":>8s}')
    for name, r in (('bare rclpy echo', echo), ('teleop_relay', relay)):
        sender_cpu = f'{100 * r["sender_cpu"]:.0f} %' if args.sender == 'process' else '-'
        cells = ''.join(f'{_ms(r["latency_us"], q):8.2f}' for _, q in quantiles)
        print(f'{name:19s} {cells}{r["lost"]:7d}{100 * r["target_cpu"]:5.0f} %{sender_cpu:>8s}')
    ratios = ''.join(f'{_ms(relay["latency_us"], q) / _ms(echo["latency_us"], q):7.2f}x'
                     for _, q in quantiles)
    print(f'{"relay / echo":19s} {ratios}')
    for name, r in (('echo', echo), ('relay', relay)):
        gaps = r['gaps_us']
        if len(gaps):
            print(f'inputs as received here while the {name} ran: interval median '
                  f'{np.median(gaps):.0f} us, p99 {np.percentile(gaps, 99):.0f} us, '
                  f'longest gap {gaps.max() / 1e3:.1f} ms')
    missing, poses = missing_from_bags(results['relay'], bags)
    print(f'recording: {len(bags)} bags, one a round; inputs missing from them: {len(missing)}; '
          f'poses sent {relay["poses"]}, in the bags {poses}')
    if missing:
        print(f'missing (round, input), the first 20: {missing[:20]}')
    p99 = _ms(relay['latency_us'], 99), _ms(echo['latency_us'], 99)
    lossless = not missing and poses == relay['poses'] and relay['lost'] == 0
    verdicts = [
        (f'relay p99 <= {P99_RATIO:g} x echo p99 ({p99[0]:.2f} ms vs {p99[1]:.2f} ms)',
         p99[0] <= P99_RATIO * p99[1]),
        ('zero loss at 1 kHz (commands relayed, inputs and poses in the bag)', lossless),
        (f'relay CPU <= {100 * RELAY_CPU:.0f} % of a core ({100 * relay["target_cpu"]:.0f} %)',
         relay['target_cpu'] <= RELAY_CPU)]
    for what, ok in verdicts:
        print(f'target {what}: ' + ('met' if ok else 'NOT met'))
    print(f'({os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f} at the end)')
    print(machine.report()[1])
    return all(ok for _, ok in verdicts)


def main(argv=None):
    argv = list(argv if argv is not None else sys.argv[1:])
    args = parse_args(argv)
    domain = args.domain_id if args.domain_id is not None else 1 + os.getpid() % 101
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    os.environ['ROS_DOMAIN_ID'] = str(domain)
    if args.role == 'sender':
        return _sender_main(args)
    if args.role == 'echo':
        return _echo_main()
    machine = Machine()
    stalls = machine_stalls()

    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from umanip_ros.core.data import bag_reader

    out = Path(tempfile.mkdtemp(prefix='umanip_bench_relay_'))
    rclpy.init()
    node = rclpy.create_node('benchmark_relay')
    receiver = Receiver(node)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    try:
        results = {target: [] for target in TARGETS}
        per_round = argparse.Namespace(**{**vars(args), 'duration': args.duration / args.rounds})
        for _ in range(args.rounds):
            for target in TARGETS:
                results[target].append(measure(target, per_round, argv, node, receiver, out))
        bags = bag_reader.find_bags(out / SESSION)
        return 0 if report(args, domain, stalls, results, bags, machine) else 1
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
        if args.keep:
            print(f'bag kept in {out / SESSION}')
        else:
            shutil.rmtree(out, ignore_errors=True)


if __name__ == '__main__':
    sys.exit(main())
