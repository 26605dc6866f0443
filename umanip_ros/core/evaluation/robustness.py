"""The robustness benchmark of the curation: many scenarios, many teacher seeds, four methods.

One data set is one scenario demonstrated by the scripted teacher with one seed (and a number of
demonstrations).  On it, :func:`evaluate_dataset` curates with each method, trains the same BC
policy on what each keeps and rolls it out on the point mass from the scenario's evaluation
start points:

- ``raw``: nothing removed;
- ``paper``: ``ConflictResolver(variant='paper')``, Algorithm 1 with the paper's tau;
- ``default``: ``ConflictResolver()``, the package's default;
- ``baseline``: :func:`~umanip_ros.core.evaluation.baseline.demonstration_baseline`, the biggest
  group of whole paths.

:func:`summarize` turns the records into one row per scenario and method (mean success, the
worst data set, fraction removed, fit time) and checks the targets of the curation;
:func:`plot_summary` draws it.  ``scripts/benchmark_curation.py`` runs it.
"""

import time

import numpy as np

from umanip_ros.core.curation.resolver import ConflictResolver
from umanip_ros.core.evaluation.baseline import demonstration_baseline
from umanip_ros.core.evaluation.pointmass import evaluate
from umanip_ros.core.policy.estimators import BCPolicy
from umanip_ros.core.task.scenario import load_scenario
from umanip_ros.core.teleop.teacher import generate_demonstrations, to_dataset

METHODS = ('raw', 'paper', 'default', 'baseline')


def curate_with(method, dataset):
    """``(keep, resolver or None)`` of one method on a dataset."""
    if method == 'raw':
        return np.ones(len(dataset), dtype=bool), None
    if method == 'baseline':
        return demonstration_baseline(dataset.states, dataset.episodes), None
    variant = 'paper' if method == 'paper' else 'consistent'
    resolver = ConflictResolver(variant=variant).fit(dataset.states, dataset.actions,
                                                     dataset.episodes)
    return resolver.keep_, resolver


def evaluate_dataset(scenario, seed, n_demos=None, methods=METHODS, trials=None):
    """One record per method for the data set of ``scenario`` (name or path) and ``seed``."""
    sc = load_scenario(scenario) if isinstance(scenario, str) else scenario
    demos = generate_demonstrations(sc, n=n_demos, seed=seed)
    dataset = to_dataset(demos)
    routes = [d.route for d in demos]
    records = []
    for method in methods:
        t0 = time.monotonic()
        keep, resolver = curate_with(method, dataset)
        fit_s = time.monotonic() - t0
        policy = BCPolicy().fit(dataset.states[keep], dataset.actions[keep],
                                state_names=dataset.state_names,
                                action_names=dataset.action_names)
        result = evaluate(policy.predict, sc, n_trials=trials, record_paths=False)
        whole = [routes[e] for e in range(len(demos)) if keep[dataset.episodes == e].all()]
        record = {
            'scenario': sc.name, 'seed': int(seed), 'demonstrations': len(demos),
            'method': method, 'success': result.success_rate, 'trials': result.trials,
            'collisions': result.collisions, 'timeouts': result.timeouts,
            'removed': float(1.0 - keep.mean()), 'fit_s': round(fit_s, 3),
            'routes': routes, 'whole_routes': whole,
        }
        if resolver is not None:
            record.update(tau=float(resolver.tau_), resolved=len(resolver.resolved_),
                          unresolved=len(resolver.unresolved_))
        records.append(record)
    return records


def _majority(scenario):
    """The route a scenario's weights favour, or None when they are even."""
    weights = [r.weight for r in scenario.routes]
    best = max(weights)
    return None if weights.count(best) > 1 else scenario.routes[weights.index(best)].name


def summarize(records):
    """Rows per (scenario, demonstrations, method) and the target checks, as plain dicts.

    Returns ``(rows, checks)``; each check is ``{'scenario', 'target', 'ok', 'detail'}``.
    """
    groups = {}
    for r in records:
        groups.setdefault((r['scenario'], r['demonstrations'], r['method']), []).append(r)
    rows = []
    for (name, n, method), rs in sorted(groups.items()):
        success = np.array([r['success'] for r in rs])
        rows.append({'scenario': name, 'demonstrations': n, 'method': method, 'sets': len(rs),
                     'mean': float(success.mean()), 'worst': float(success.min()),
                     'removed': float(np.mean([r['removed'] for r in rs])),
                     'fit_s': float(np.mean([r['fit_s'] for r in rs])),
                     'unresolved': int(sum(r.get('unresolved', 0) for r in rs))})
    by = {(r['scenario'], r['demonstrations'], r['method']): r for r in rows}
    checks = []
    for (name, n, method), row in sorted(by.items()):
        if method != 'default':
            continue
        key = f'{name} ({n} demonstrations)'
        checks.append({'scenario': key, 'target': 'default: mean >= 95 %, worst >= 85 %',
                       'ok': row['mean'] >= 0.95 and row['worst'] >= 0.85,
                       'detail': f'mean {row["mean"]:.0%}, worst {row["worst"]:.0%}'})
        base = by.get((name, n, 'baseline'))
        raw = by.get((name, n, 'raw'))
        sc = load_scenario(name)
        if len(sc.routes) == 1:
            ok = row['removed'] <= 0.02 and (raw is None or row['mean'] >= raw['mean'])
            checks.append({'scenario': key,
                           'target': 'consistent control: <= 2 % removed, success unchanged',
                           'ok': ok, 'detail': f'removed {row["removed"]:.1%}, success '
                                               f'{row["mean"]:.0%}' +
                                               (f' (raw {raw["mean"]:.0%})' if raw else '')})
        elif base is not None:
            ok = row['mean'] >= base['mean'] and row['removed'] < base['removed']
            checks.append({'scenario': key,
                           'target': 'ahead of the baseline: success >= and removed <',
                           'ok': ok,
                           'detail': f'success {row["mean"]:.0%} vs {base["mean"]:.0%}, removed '
                                     f'{row["removed"]:.1%} vs {base["removed"]:.1%}'})
        majority = _majority(sc) if len(sc.routes) > 1 else None
        if majority is not None:
            mine = groups[(name, n, 'default')]
            kept = [set(r['whole_routes']) == {majority} for r in mine]
            checks.append({'scenario': key, 'target': f'majority route ({majority}) kept in '
                                                      'every data set',
                           'ok': all(kept), 'detail': f'{sum(kept)} of {len(kept)} data sets'})
    return rows, checks


def format_summary(rows, checks):
    """The rows and checks as the text table the benchmark prints."""
    head = (f'{"scenario":26s} {"demos":>5s} {"method":9s} {"sets":>4s} {"mean":>6s} '
            f'{"worst":>6s} {"removed":>8s} {"fit s":>6s}')
    lines = [head, '-' * len(head)]
    for r in rows:
        lines.append(f'{r["scenario"]:26s} {r["demonstrations"]:>5d} {r["method"]:9s} '
                     f'{r["sets"]:>4d} {r["mean"]:>6.0%} {r["worst"]:>6.0%} '
                     f'{r["removed"]:>8.1%} {r["fit_s"]:>6.2f}' +
                     (f'  ({r["unresolved"]} unresolved)' if r['unresolved'] else ''))
    lines.append('')
    for c in checks:
        lines.append(f'{"ok " if c["ok"] else "MISS"} {c["scenario"]}: {c["target"]}: '
                     f'{c["detail"]}')
    return '\n'.join(lines)


def plot_summary(path, rows):
    """Mean success (bars) and worst data set (dots), and the fraction removed, per method."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    names = sorted({(r['scenario'], r['demonstrations']) for r in rows})
    methods = [m for m in METHODS if any(r['method'] == m for r in rows)]
    by = {(r['scenario'], r['demonstrations'], r['method']): r for r in rows}
    width = 0.8 / len(methods)
    x = np.arange(len(names))
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(max(8, 1.3 * len(names)), 7), sharex=True)
    for k, method in enumerate(methods):
        got = [by.get((*n, method)) for n in names]
        mean = [g['mean'] if g else np.nan for g in got]
        worst = [g['worst'] if g else np.nan for g in got]
        removed = [g['removed'] if g else np.nan for g in got]
        pos = x - 0.4 + width * (k + 0.5)
        top.bar(pos, mean, width, label=method)
        top.plot(pos, worst, 'k.', ms=6)
        bottom.bar(pos, removed, width, label=method)
    top.axhline(0.95, color='g', lw=0.8, ls='--')
    top.set_ylabel('success (bar: mean, dot: worst data set)')
    top.set_ylim(0, 1.05)
    top.legend(fontsize=8, ncol=len(methods), loc='lower left')
    bottom.set_ylabel('fraction of samples removed')
    bottom.set_xticks(x, [f'{s}\n({n})' for s, n in names], rotation=30, ha='right',
                      fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
