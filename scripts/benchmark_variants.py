#!/usr/bin/env python3
"""Benchmark: is the default curation variant better than the paper's literal Algorithm 1?

For each scenario and each teacher seed, the scripted teacher records a fresh set of
inconsistent demonstrations; BC policies are trained on the raw data, on the data curated with
``variant='paper'`` and with the default ``variant='consistent'``, and each is evaluated on 20
point-mass trials.  One seed is one data set, so the spread over seeds shows how much a result
depends on which demonstrations the teacher happened to give.

Usage: ``python scripts/benchmark_variants.py [--seeds 0 1 2 3 4] [--scenario NAME ...]``
"""

import argparse
import os
import sys
import time


def main():
    sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    from umanip_ros.core.evaluation.pointmass import evaluate
    from umanip_ros.core.policy import BCPolicy
    from umanip_ros.core.curation.resolver import ConflictResolver
    from umanip_ros.core.task.scenario import load_scenario
    from umanip_ros.core.teleop.teacher import generate_demonstrations, to_dataset

    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--seeds', type=int, nargs='+', default=[0, 1, 2, 3, 4])
    parser.add_argument('--scenario', action='append')
    args = parser.parse_args()
    names = args.scenario or ['one_obstacle', 'two_obstacles']
    policies = ('raw', 'paper', 'consistent')
    print(f'{"scenario":14s} {"seed":>4s}  ' + '  '.join(f'{p:>12s}' for p in policies)
          + '  removed paper/consistent', flush=True)
    for name in names:
        sc = load_scenario(name)
        total = {p: [0, 0] for p in policies}
        for seed in args.seeds:
            t0 = time.monotonic()
            ds = to_dataset(generate_demonstrations(sc, seed=seed))
            keeps, row = {'raw': None}, {}
            for variant in ('paper', 'consistent'):
                keeps[variant] = ConflictResolver(variant=variant).fit(
                    ds.states, ds.actions, ds.episodes).keep_
            for p in policies:
                keep = keeps[p]
                s, a = (ds.states, ds.actions) if keep is None else \
                    (ds.states[keep], ds.actions[keep])
                r = evaluate(BCPolicy().fit(s, a).predict, sc)
                row[p] = f'{r.successes:2d}/{r.trials} c{r.collisions:<2d}t{r.timeouts:<2d}'
                total[p][0] += r.successes
                total[p][1] += r.trials
            removed = f'{int((~keeps["paper"]).sum())}/{int((~keeps["consistent"]).sum())}'
            print(f'{name:14s} {seed:>4d}  ' + '  '.join(f'{row[p]:>12s}' for p in policies)
                  + f'  {removed} of {len(ds)} ({time.monotonic() - t0:.0f} s)', flush=True)
        print(f'{name:14s} {"all":>4s}  ' + '  '.join(
            f'{total[p][0]:>4d}/{total[p][1]:<3d} {total[p][0] / total[p][1]:4.0%}'
            for p in policies), flush=True)


if __name__ == '__main__':
    main()
