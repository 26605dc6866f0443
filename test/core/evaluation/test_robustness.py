"""The robustness benchmark's parts: the demonstration-level baseline, one data set, the checks."""

import numpy as np

from umanip_ros.core.evaluation import robustness
from umanip_ros.core.evaluation.baseline import demonstration_baseline, resample_path


def test_paths_are_resampled_by_arc_length():
    path = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 0.0], [1.0, 2.0]])
    out = resample_path(path, points=4)
    np.testing.assert_allclose(out, [[0, 0], [1, 0], [1, 1], [1, 2]])


def test_baseline_keeps_the_biggest_group_of_whole_demonstrations(make_fork_demos):
    s, a, e, sides = make_fork_demos(n_demos=7, sides=[1, 1, -1, 1, -1, 1, 1])
    keep = demonstration_baseline(s, e)
    kept = sorted(set(e[keep].tolist()))
    assert kept == [i for i, k in enumerate(sides) if k == 1]
    assert all(keep[e == i].all() for i in kept)


def test_one_data_set_gives_one_record_per_method():
    records = robustness.evaluate_dataset('one_obstacle', seed=0, n_demos=4,
                                          methods=('raw', 'baseline'), trials=2)
    assert [r['method'] for r in records] == ['raw', 'baseline']
    for r in records:
        assert r['scenario'] == 'one_obstacle' and r['demonstrations'] == 4
        assert r['trials'] == 2 and 0.0 <= r['success'] <= 1.0
        assert len(r['routes']) == 4
    assert records[0]['removed'] == 0.0 and records[1]['removed'] > 0.3


def _record(scenario, method, success, removed, whole=('left',)):
    return {'scenario': scenario, 'seed': 0, 'demonstrations': 10, 'method': method,
            'success': success, 'removed': removed, 'fit_s': 1.0, 'whole_routes': list(whole)}


def test_the_targets_are_checked_per_scenario():
    records = [_record('one_obstacle', 'default', 1.0, 0.1), _record('one_obstacle', 'default',
                                                                     0.8, 0.1),
               _record('one_obstacle', 'baseline', 1.0, 0.5),
               _record('one_obstacle_consistent', 'default', 1.0, 0.0),
               _record('one_obstacle_consistent', 'raw', 1.0, 0.0),
               _record('uneven_split', 'default', 1.0, 0.3, whole=('above',)),
               _record('uneven_split', 'baseline', 1.0, 0.4)]
    rows, checks = robustness.summarize(records)
    row = next(r for r in rows if r['scenario'] == 'one_obstacle' and r['method'] == 'default')
    assert row['mean'] == 0.9 and row['worst'] == 0.8 and row['sets'] == 2
    by = {(c['scenario'].split(' ')[0], c['target'].split(':')[0]): c['ok'] for c in checks}
    assert by[('one_obstacle', 'default')] is False                   # worst 80 %
    assert by[('one_obstacle', 'ahead of the baseline')] is False     # success 90 < 100
    assert by[('one_obstacle_consistent', 'consistent control')] is True
    assert by[('uneven_split', 'majority route (below) kept in every data set')] is False
    text = robustness.format_summary(rows, checks)
    assert 'MISS' in text and 'one_obstacle_consistent' in text


def test_the_summary_plot_is_written(tmp_path):
    rows, _ = robustness.summarize([_record('one_obstacle', m, 1.0, 0.2)
                                    for m in ('raw', 'default')])
    path = robustness.plot_summary(tmp_path / 'r.png', rows)
    assert path.stat().st_size > 5_000
