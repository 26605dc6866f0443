#!/usr/bin/env python3
"""Benchmark the curator's memory over many calls: its resident set after each of ``--calls``.

The ``curator`` node runs in its own process, as ``ros2 run umanip_ros curator`` would; this
script writes ``--demos`` scripted-teacher demonstrations of ``--scenario`` as bags into a
temporary ``data_root``, then calls ``/curator/resolve_conflicts`` once to warm up and
``--calls`` times (100) more, one after the other, and reads the node's resident memory
(``VmRSS`` in ``/proc``) before the first call and after each.  Each call's output folder is
deleted after it (the node never reads it).  The training budgets are cut (``--steps``) so that
a call takes seconds: what a call keeps does not depend on how long it trains.

The warm-up call loads, once, what every curation needs and the node does not load at start:
torch's optimizer imports ``torch._dynamo`` (about 70 MB of modules) when the first one is made,
matplotlib is imported with its fonts for the first plot.  The growth is counted from after it:
what the calls keep.  It prints the curve (call, seconds, resident MB, growth), then the peak
growth against the target (< 50 MB over 100 calls).  Exit status 0 when the target is met.

Run ``python scripts/benchmark_curator_memory.py`` (``--help`` for options).  DDS stays on this
machine (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``) in domain ``--domain-id`` (default: from
the process id).
"""

import argparse
import json
import os
from pathlib import Path
import shutil
import signal
import subprocess
import sys
import tempfile
import time

#: Peak growth of the resident set over the calls that the curator must stay under (MB).
TARGET_MB = 50.0
PROCESS_TIMEOUT_S = 60.0
CALL_TIMEOUT_S = 600.0
#: How often a call checks that the curator still runs (s).
POLL_S = 0.5


def parse_args(argv):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--calls', type=int, default=100, help='service calls (100)')
    parser.add_argument('--demos', type=int, default=4, help='demonstrations curated (4)')
    parser.add_argument('--scenario', default='one_obstacle', help='scenario (one_obstacle)')
    parser.add_argument('--steps', type=int, default=300,
                        help='uncertainty_steps and policy_steps of each call (300)')
    parser.add_argument('--every', type=int, default=1, help='print every n-th call (1)')
    parser.add_argument('--domain-id', type=int, default=None,
                        help='ROS_DOMAIN_ID (default: 1..101 from the process id)')
    return parser.parse_args(argv)


def resident_mb(pid):
    """Resident set size of a process (Linux /proc), MB."""
    for line in Path(f'/proc/{pid}/status').read_text().splitlines():
        if line.startswith('VmRSS:'):
            return int(line.split()[1]) / 1024
    raise RuntimeError(f'no VmRSS for process {pid}')


def write_bags(root, scenario_name, demos):
    from umanip_ros.core.evaluation.experiment import write_demonstration_bags
    from umanip_ros.core.task.scenario import load_scenario
    from umanip_ros.core.teleop.teacher import generate_demonstrations
    scenario = load_scenario(scenario_name)
    write_demonstration_bags(generate_demonstrations(scenario, n=demos), scenario,
                             root / 'session')


def _call(executor, client, call, curator):
    """One call of ~/resolve_conflicts; returns (seconds, reply) and deletes its output.

    Raises as soon as the ``curator`` process is gone: its answer would never come.
    """
    from std_srvs.srv import Trigger
    t0 = time.monotonic()
    future = client.call_async(Trigger.Request())
    while not future.done() and time.monotonic() < t0 + CALL_TIMEOUT_S:
        if curator.poll() is not None:
            raise RuntimeError(f'call {call}: the curator exited (status {curator.returncode})')
        executor.spin_until_future_complete(future, timeout_sec=POLL_S)
    if not future.done():
        raise TimeoutError(f'call {call}: no answer in {CALL_TIMEOUT_S:g} s')
    reply = future.result()
    if reply.success:
        shutil.rmtree(json.loads(reply.message)['output_dir'], ignore_errors=True)
    else:
        print(f'call {call} failed: {reply.message}')
    return time.monotonic() - t0, reply


def main(argv=None):
    args = parse_args(argv)
    domain = args.domain_id if args.domain_id is not None else 1 + os.getpid() % 101
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    os.environ['ROS_DOMAIN_ID'] = str(domain)
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from std_srvs.srv import Trigger

    root = Path(tempfile.mkdtemp(prefix='umanip_bench_curator_'))
    write_bags(root, args.scenario, args.demos)
    curator = subprocess.Popen(
        [sys.executable, '-m', 'umanip_ros.nodes.curator', '--ros-args',
         '-p', f'data_root:={root}', '-p', 'bag_path:=session', '-p', 'output_dir:=out',
         '-p', f'uncertainty_steps:={args.steps}', '-p', f'policy_steps:={args.steps}',
         '--log-level', 'warn'], env=os.environ.copy())
    rclpy.init()
    node = rclpy.create_node('benchmark_curator_memory')
    client = node.create_client(Trigger, '/curator/resolve_conflicts')
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        if not client.wait_for_service(timeout_sec=PROCESS_TIMEOUT_S):
            raise TimeoutError('the curator\'s ~/resolve_conflicts did not come up')
        at_start = resident_mb(curator.pid)
        took, reply = _call(executor, client, 0, curator)
        warm = resident_mb(curator.pid)
        print(f'curator memory over {args.calls} calls of ~/resolve_conflicts: {args.demos} '
              f'demonstrations of {args.scenario}, {args.steps} training steps, '
              f'ROS_DOMAIN_ID={domain}')
        print(f'resident at start {at_start:.0f} MB; after the warm-up call ({took:.1f} s) '
              f'{warm:.0f} MB ({warm - at_start:+.0f} MB, loaded once)')
        print(f'{"call":>5s} {"s":>6s} {"MB":>7s} {"growth":>7s}', flush=True)
        curve, failures = [], int(not reply.success)
        for call in range(1, args.calls + 1):
            took, reply = _call(executor, client, call, curator)
            failures += not reply.success
            curve.append(resident_mb(curator.pid))
            if call % args.every == 0 or call in (1, args.calls):
                print(f'{call:>5d} {took:>6.1f} {curve[-1]:>7.0f} {curve[-1] - warm:>+7.1f}',
                      flush=True)
        peak = max(curve) - warm
        print(f'peak growth {peak:+.1f} MB (call {curve.index(max(curve)) + 1}), at the end '
              f'{curve[-1] - warm:+.1f} MB, since start {max(curve) - at_start:+.1f} MB; '
              f'{failures} failed calls ({os.cpu_count()} cores, load average '
              f'{os.getloadavg()[0]:.1f})')
        ok = peak < TARGET_MB and failures == 0
        print(f'target (peak growth < {TARGET_MB:g} MB, no failure): '
              + ('met' if ok else 'NOT met'))
        return 0 if ok else 1
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
        curator.send_signal(signal.SIGINT)
        try:
            curator.wait(PROCESS_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            curator.kill()
        shutil.rmtree(root, ignore_errors=True)


if __name__ == '__main__':
    sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    sys.exit(main())
