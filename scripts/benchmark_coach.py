#!/usr/bin/env python3
"""Benchmark the coach: from a bag appearing in the session folder to the published update.

The coach runs in its own process, as ``ros2 run umanip_ros coach`` would, with the defaults
of ``config/coach.yaml`` (the curator's detection, pictures on) on a session folder; this script
is the relay.  The scripted teacher records ``--demos`` (10) demonstrations of ``--scenario``
into bags in a staging folder first; then the script moves them into the session folder one at
a time (``os.rename``, as the relay moves a closed bag into place) and times, for each, until
this process receives on ``/coach/status``:

- the first update that counts it (a warm update, or from scratch for the first bag): the
  latency the issue's target (2 s for a session of 10 demonstrations) is about;
- the confirmed update (the fit from scratch, the curator's decision on the same bags), and
  whether the first update's decision was already the same (votes, tie, who loses a branch).

By default the next bag comes once the coach is idle (the confirmation made and the picture
drawn); ``--period S`` moves one every S s instead, as a fast teacher would, so that a bag can
arrive while the coach confirms or draws (the confirmation then gives way).  Prints a line per
demonstration, with the load average beside it, and the median and worst first-update latency.
DDS stays on this machine (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``) in ``--domain-id``
(default: from the process id).

Usage::

    python scripts/benchmark_coach.py [--demos 10] [--scenario one_obstacle] [--period S]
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
import threading
import time

#: Longest wait for one update, and for the coach to start.
TIMEOUT_S = 300.0


class Statuses:
    """``/coach/status`` as it arrives, stamped on receipt (this process's monotonic clock)."""

    def __init__(self, node):
        from std_msgs.msg import String

        from umanip_ros.nodes.qos import LATCHED
        self.lock = threading.Lock()
        self.received = []
        node.create_subscription(String, '/coach/status', self._on_status, LATCHED)

    def _on_status(self, msg):
        t = time.monotonic()
        with self.lock:
            self.received.append((t, json.loads(msg.data)))

    def first(self, predicate, after, timeout=TIMEOUT_S):
        """(time, status) of the first status received after ``after`` that ``predicate``
        accepts; waits for it."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self.lock:
                hit = next(((t, s) for t, s in self.received if t >= after and predicate(s)),
                           None)
            if hit:
                return hit
            time.sleep(0.005)
        raise TimeoutError(f'no matching /coach/status within {timeout:g} s')


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('--demos', type=int, default=10, help='demonstrations (10)')
    p.add_argument('--scenario', default='one_obstacle')
    p.add_argument('--seed', type=int, default=0, help='teacher seed (0)')
    p.add_argument('--period', type=float, default=None,
                   help='seconds between bags (default: each once the coach is idle)')
    p.add_argument('--niceness', type=int, default=None,
                   help="the coach's worker thread's nice value (default: config/coach.yaml)")
    p.add_argument('--domain-id', type=int, default=None,
                   help='ROS_DOMAIN_ID (default: 1..101 from the process id)')
    p.add_argument('--keep', action='store_true', help='keep the session folder')
    args = p.parse_args(argv)
    domain = args.domain_id if args.domain_id is not None else 1 + os.getpid() % 101
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    os.environ['ROS_DOMAIN_ID'] = str(domain)
    os.environ.setdefault('MPLBACKEND', 'Agg')
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from umanip_ros.core.curation.feedback import disagreements
    from umanip_ros.core.evaluation.experiment import write_demonstration_bags
    from umanip_ros.core.task.scenario import load_scenario
    from umanip_ros.core.teleop.teacher import generate_demonstrations

    scenario = load_scenario(args.scenario)
    root = Path(tempfile.mkdtemp(prefix='umanip_bench_coach_'))
    bags = write_demonstration_bags(generate_demonstrations(scenario, n=args.demos,
                                                            seed=args.seed),
                                    scenario, root / 'stage')
    session = root / 'session'
    session.mkdir()
    dims = ['x', 'y', 'z'][:scenario.dims]
    coach = subprocess.Popen(
        [sys.executable, '-m', 'umanip_ros.nodes.coach', '--ros-args',
         '-p', f'session_dir:={session}', '-p', f'scenario:={args.scenario}',
         '-p', f'state_names:={json.dumps(dims)}',
         '-p', f'action_names:={json.dumps(["v" + f for f in dims])}',
         *(['-p', f'niceness:={args.niceness}'] if args.niceness is not None else []),
         '--log-level', 'warn'], env=os.environ.copy())
    rclpy.init()
    node = rclpy.create_node('benchmark_coach')
    statuses = Statuses(node)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    rows = []
    try:
        statuses.first(lambda s: s['demonstrations'] == 0, 0.0)   # the coach is up
        print(f'coach benchmark: {args.demos} demonstrations of {args.scenario} (seed '
              f'{args.seed}), one bag '
              + (f'every {args.period:g} s' if args.period else 'each time the coach is idle')
              + (f', coach niceness {args.niceness}' if args.niceness is not None else '')
              + f', ROS_DOMAIN_ID={domain}', flush=True)
        moved = []
        for k, bag in enumerate(bags, 1):
            t = time.monotonic()
            os.rename(bag, session / bag.name)
            moved.append(t)
            # Counted in bags: a bag may hold several demonstrations (split at gaps).
            first_t, first = statuses.first(lambda s, k=k: len(s['bags']) == k, t)
            line = (f'demonstration {k:2d}: first update after {first_t - t:5.2f} s '
                    f'({first["fit"]}, fit {first["fit_s"]:.2f} s, '
                    f'{len(first["conflicts"])} conflict(s))')
            if args.period:
                rows.append(first_t - t)
                print(f'{line}; load {os.getloadavg()[0]:.2f}', flush=True)
                time.sleep(max(0.0, t + args.period - time.monotonic()))
                continue
            done_t, done = statuses.first(
                lambda s, k=k: len(s['bags']) == k and s['confirmed'], t)
            if done.get('picture'):
                deadline = time.monotonic() + TIMEOUT_S
                while not Path(done['picture']).exists() and time.monotonic() < deadline:
                    time.sleep(0.01)
            rows.append(first_t - t)
            same = 'the same decision' if not disagreements(first['conflicts'],
                                                            done['conflicts']) else 'differs'
            print(f'{line}; confirmed after {done_t - t:5.2f} s ({same}); '
                  f'load {os.getloadavg()[0]:.2f}', flush=True)
        last_t, last = statuses.first(
            lambda s: len(s['bags']) == len(bags) and s['confirmed'], moved[-1])
        print(f'last report ({last["fit"]}, {last_t - moved[-1]:.2f} s after the last bag): '
              f'{last["summary"]}')
        rows.sort()
        print(f'first update: median {rows[len(rows) // 2]:.2f} s, worst {rows[-1]:.2f} s '
              f'(target 2 s); load average {" ".join(f"{v:.2f}" for v in os.getloadavg())} '
              f'on {os.cpu_count()} cores')
    finally:
        coach.send_signal(signal.SIGINT)
        try:
            coach.wait(30)
        except subprocess.TimeoutExpired:
            coach.kill()   # it only reads: nothing is lost
            coach.wait()
        executor.shutdown()
        spinner.join(5)
        node.destroy_node()
        rclpy.try_shutdown()
        if not args.keep:
            shutil.rmtree(root)
        else:
            print(f'session kept in {session}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
