#!/usr/bin/env python3
"""Robustness benchmark of the curation: every scenario, many teacher seeds, four methods.

For each scenario and teacher seed the scripted teacher records a fresh data set; BC on the raw
data, on the paper variant's curation, on the default curation and on the demonstration-level
baseline is rolled out on the point mass (``umanip_ros.core.evaluation.robustness``).  Prints,
per scenario and method, the mean success, the worst data set, the fraction of samples removed
and the fit time, then the targets the curation must meet; writes every record
(``records.jsonl``), the table (``summary.txt``) and a plot (``robustness.png``) into ``--out``.
``--sweep`` adds the same for other numbers of demonstrations (detection with few of them).

Usage::

    python scripts/benchmark_curation.py [--scenarios NAME ...] [--seeds 10] [--jobs 2]
        [--sweep 4 6 10 20 --sweep-scenarios one_obstacle three_gaps] [--out DIR]
"""

import argparse
import json
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path


def _task(args):
    from umanip_ros.core.evaluation.robustness import evaluate_dataset
    scenario, seed, n, methods, trials = args
    return evaluate_dataset(scenario, seed, n_demos=n, methods=methods, trials=trials)


def main(argv=None):
    os.environ.setdefault('MPLBACKEND', 'Agg')
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from umanip_ros.core.evaluation import robustness
    from umanip_ros.core.task.scenario import list_scenarios

    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('--scenarios', nargs='+', default=None, help='default: every shipped one')
    p.add_argument('--seeds', type=int, default=10, help='teacher seeds 0 .. N-1 (default 10)')
    p.add_argument('--methods', nargs='+', default=list(robustness.METHODS),
                   choices=robustness.METHODS)
    p.add_argument('--trials', type=int, default=None, help="default: the scenario's")
    p.add_argument('--sweep', type=int, nargs='*', default=[],
                   help='also run these numbers of demonstrations')
    p.add_argument('--sweep-scenarios', nargs='+', default=['one_obstacle', 'three_gaps'])
    p.add_argument('--jobs', type=int, default=os.cpu_count() or 1)
    p.add_argument('--out', default='benchmark_curation')
    args = p.parse_args(argv)

    scenarios = args.scenarios or list_scenarios()
    tasks = [(s, seed, None, tuple(args.methods), args.trials)
             for s in scenarios for seed in range(args.seeds)]
    tasks += [(s, seed, n, tuple(args.methods), args.trials)
              for n in args.sweep for s in args.sweep_scenarios for seed in range(args.seeds)]
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    print(f'{len(tasks)} data sets, {len(args.methods)} methods each, {args.jobs} processes',
          flush=True)
    t0 = time.monotonic()
    records = []
    with open(out / 'records.jsonl', 'w') as fh, ProcessPoolExecutor(args.jobs) as pool:
        for k, rs in enumerate(pool.map(_task, tasks), 1):
            records += rs
            for r in rs:
                fh.write(json.dumps(r) + '\n')
            fh.flush()
            line = '  '.join(f'{r["method"]} {r["success"]:.0%}/{r["removed"]:.0%}' for r in rs)
            print(f'[{k}/{len(tasks)} {time.monotonic() - t0:5.0f} s] {rs[0]["scenario"]} '
                  f'seed {rs[0]["seed"]} ({rs[0]["demonstrations"]} demos): {line}', flush=True)
    rows, checks = robustness.summarize(records)
    text = robustness.format_summary(rows, checks)
    print('\n' + text)
    (out / 'summary.txt').write_text(text + '\n')
    robustness.plot_summary(out / 'robustness.png', rows)
    print(f'\n{time.monotonic() - t0:.0f} s; records, summary and plot in {out}/')
    return 0 if all(c['ok'] for c in checks) else 1


if __name__ == '__main__':
    sys.exit(main())
