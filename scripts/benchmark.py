#!/usr/bin/env python3
"""Benchmark: curation time and peak memory for 1k to 1M samples, and policy inference latency.

Each size runs in a fresh subprocess, so that its peak resident memory (``ru_maxrss``) is its
own.  The samples are scripted-teacher demonstrations of the one-obstacle scenario (about 870
samples each, conflicting near the start), so the numbers include real conflict clusters.
"Curation" is what the curator does after reading the bags: uncertainty estimation, clustering,
KDE, removal (all passes of the default variant) and retraining the BC policy on what is kept.
Further rows: the whole ``umanip curate`` command on 10 demonstrations from bags on disk, as a
user runs it (a new process: start-up, imports, reading, curating, writing the curated bags,
both policies, plots, report), by wall clock and CPU time (its forked processes included: the
worker that reads, resolves and draws, the one that trains the comparison policy), the median
of three runs; the same with ``--jobs 1`` (everything in one process) and
with ``--no-plots --no-raw-policy``; one more demonstration added to a curated session
with ``warm_start`` (what the live feedback of the coach pays per demonstration); and the
inference time of one policy step.  Last, how fast the machine was (``scripts/machine.py``: a
fixed workload timed at the start and at the end, and the hypervisor's share of the CPU time in
between).

Usage: ``python scripts/benchmark.py [--sizes 1000 10000 100000 1000000] [--json FILE]``
"""

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
import timeit

from machine import Machine


def synthetic(n, seed=0):
    """Exactly ``n`` samples of scripted-teacher demonstrations (states, actions, episodes)."""
    from umanip_ros.core.task.scenario import load_scenario
    from umanip_ros.core.teleop.teacher import generate_demonstrations, to_dataset
    scenario = load_scenario('one_obstacle')
    demos = max(2, n // 800)
    while True:
        ds = to_dataset(generate_demonstrations(scenario, n=demos, seed=seed))
        if len(ds) >= n:
            return ds.states[:n], ds.actions[:n], ds.episodes[:n]
        demos = int(demos * n / len(ds)) + 2


def run_size(n, variant):
    from umanip_ros.core.policy import BCPolicy
    from umanip_ros.core.curation.resolver import ConflictResolver
    from umanip_ros.core.curation.resolver import import_libraries
    s, a, e = synthetic(n)
    import_libraries()      # what the curator node does at its start
    t0, c0 = time.perf_counter(), time.process_time()
    res = ConflictResolver(variant=variant).fit(s, a, e)
    t1 = time.perf_counter()
    BCPolicy().fit(s[res.keep_], a[res.keep_], state_names=('x', 'y'),
                   action_names=('vx', 'vy'))
    t2, c2 = time.perf_counter(), time.process_time()
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return {'samples': int(len(s)), 'demonstrations': int(e.max() + 1), 'variant': variant,
            'resolve_s': round(t1 - t0, 2), 'retrain_s': round(t2 - t1, 2),
            'total_s': round(t2 - t0, 2), 'cpu_s': round(c2 - c0, 2), 'peak_mb': round(peak_mb),
            'conflict_clusters': len(res.conflict_clusters_),
            'removed': int((~res.keep_).sum())}


def children_cpu():
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def run_pipeline(*options, repeats=3):
    """``umanip curate`` on the same 10 bags ``repeats`` times, each into a new folder: the
    median run's figures, and every run's wall clock."""
    from umanip_ros.core.evaluation.experiment import write_demonstration_bags
    from umanip_ros.core.task.scenario import load_scenario
    from umanip_ros.core.teleop.teacher import generate_demonstrations
    scenario = load_scenario('one_obstacle')
    runs = []
    with tempfile.TemporaryDirectory() as tmp:
        session = os.path.join(tmp, 'session')
        write_demonstration_bags(generate_demonstrations(scenario, n=10), scenario, session)
        for k in range(repeats):
            out = os.path.join(tmp, f'out{k}')
            t0, c0 = time.perf_counter(), children_cpu()
            subprocess.run([sys.executable, '-m', 'umanip_ros.cli', 'curate', session, '--out',
                            out, *options], check=True, capture_output=True)
            total, cpu = time.perf_counter() - t0, children_cpu() - c0
            with open(os.path.join(out, 'report.json')) as f:
                report = json.load(f)
            runs.append((total, cpu, report))
    total, cpu, report = sorted(runs, key=lambda run: run[0])[len(runs) // 2]
    return {'samples': report['counts']['samples'], 'options': list(options),
            'jobs': report['jobs'], 'wall_s': round(total, 2), 'cpu_s': round(cpu, 2),
            'walls_s': [round(run[0], 2) for run in runs],
            'durations': {k: round(v, 2) for k, v in report['durations'].items()}}


def run_warm():
    from umanip_ros.core.curation.resolver import ConflictResolver, import_libraries
    s, a, e = synthetic(10000)
    import_libraries()
    last = e.max()
    resolver = ConflictResolver(warm_start=True)
    t0 = time.perf_counter()
    resolver.fit(s[e < last], a[e < last], e[e < last])
    t1, c1 = time.perf_counter(), time.process_time()
    resolver.fit(s, a, e)
    t2, c2 = time.perf_counter(), time.process_time()
    cold = ConflictResolver().fit(s, a, e)
    t3, c3 = time.perf_counter(), time.process_time()
    return {'samples': int(len(s)), 'demonstrations': int(last + 1),
            'first_s': round(t1 - t0, 2), 'one_more_warm_s': round(t2 - t1, 2),
            'one_more_cold_s': round(t3 - t2, 2), 'one_more_warm_cpu_s': round(c2 - c1, 2),
            'one_more_cold_cpu_s': round(c3 - c2, 2),
            'same_rejected': sorted(cold.rejected_) == sorted(resolver.rejected_),
            'same_samples': round(float((cold.keep_ == resolver.keep_).mean()), 4)}


def latency():
    from umanip_ros.core.policy import BCPolicy, MDNPolicy
    s, a, _ = synthetic(10000)
    out = {}
    for name, cls in (('bc', BCPolicy), ('mdn', MDNPolicy)):
        policy = cls(steps=200).fit(s, a)
        x = s[123].copy()
        timer = timeit.Timer(lambda: policy.predict(x))
        loops = 20000
        best = min(timer.repeat(repeat=5, number=loops)) / loops
        out[name + '_us'] = round(best * 1e6, 2)
    return out


def child(kind, arg):
    result = {'size': lambda: run_size(int(arg), 'consistent'),
              'paper': lambda: run_size(int(arg), 'paper'),
              'pipeline': run_pipeline,
              'pipeline_one_process': lambda: run_pipeline('--jobs', '1'),
              'pipeline_lean': lambda: run_pipeline('--no-plots', '--no-raw-policy'),
              'warm': run_warm, 'latency': latency}[kind]()
    print(json.dumps(result))


def spawn(kind, arg=''):
    out = subprocess.run([sys.executable, __file__, '--child', kind, str(arg)],
                         check=True, capture_output=True, text=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--sizes', type=int, nargs='+', default=[1000, 10000, 100000, 1000000])
    parser.add_argument('--json', help='also write the results to this file')
    parser.add_argument('--child', nargs=2, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        return child(*args.child)

    results = {'sizes': []}
    machine = Machine()
    print(f'load average at the start: {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores '
          '(CPU seconds are what a wall clock gives on an idle machine: single-threaded work)')
    print(f'{"samples":>9s} {"demos":>6s} {"resolve s":>10s} {"retrain s":>10s} '
          f'{"total s":>8s} {"CPU s":>6s} {"peak MB":>8s} {"clusters":>8s} {"removed":>8s}',
          flush=True)
    for n in args.sizes:
        r = spawn('size', n)
        results['sizes'].append(r)
        print(f'{r["samples"]:>9d} {r["demonstrations"]:>6d} {r["resolve_s"]:>10.2f} '
              f'{r["retrain_s"]:>10.2f} {r["total_s"]:>8.2f} {r["cpu_s"]:>6.2f} '
              f'{r["peak_mb"]:>8d} {r["conflict_clusters"]:>8d} {r["removed"]:>8d}', flush=True)
    for kind in ('pipeline', 'pipeline_one_process', 'pipeline_lean'):
        r = spawn(kind)
        results[kind + '_10_demos'] = r
        print(f'\numanip curate {" ".join(r["options"])} on 10 demonstrations from bags '
              f'({r["samples"]} samples), a new process, {r["jobs"]} process(es) after '
              f'reading, median of {len(r["walls_s"])} runs {r["walls_s"]}: {r["wall_s"]:.2f} s '
              f'wall clock, {r["cpu_s"]:.2f} s CPU; stages (wall): {r["durations"]}', flush=True)
    r = spawn('warm')
    results['warm_start'] = r
    print(f'one more demonstration ({r["demonstrations"]}th, {r["samples"]} samples in all) '
          f'with warm_start: {r["one_more_warm_s"]:.2f} s, {r["one_more_warm_cpu_s"]:.2f} s CPU '
          f'(from scratch {r["one_more_cold_s"]:.2f} s, {r["one_more_cold_cpu_s"]:.2f} s CPU; '
          f'first fit {r["first_s"]:.2f} s); the same demonstrations rejected as from '
          f'scratch: {r["same_rejected"]}, the same keep decision for '
          f'{100 * r["same_samples"]:.1f} % of the samples', flush=True)
    r = spawn('latency')
    results['inference'] = r
    print(f'policy inference, one state (numpy): BC {r["bc_us"]:.1f} us, '
          f'MDN {r["mdn_us"]:.1f} us per step', flush=True)
    results['machine'], line = machine.report()
    print(line)
    if args.json:
        with open(args.json, 'w') as f:
            json.dump(results, f, indent=2)


if __name__ == '__main__':
    sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    main()
