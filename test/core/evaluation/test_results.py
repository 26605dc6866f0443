"""The results table: the paper's numbers beside ours, a line per policy, the curation's counts."""

import numpy as np
import pytest
from matplotlib.figure import Figure

from umanip_ros.core.evaluation.pointmass import evaluate
from umanip_ros.core.evaluation.results import format_results, PAPER_RESULTS, plot_trials
from umanip_ros.core.task.scenario import load_scenario


def test_table():
    # One success and one collision, as EvaluationResult.to_dict() gives them.
    r = {'trials': 2, 'successes': 1, 'collisions': 1, 'timeouts': 0, 'stalls': 0}
    results = {'scenarios': {'one_obstacle': {
        'clusters': 1, 'removed': 12, 'samples': 100, 'demonstrations': 10,
        'paper_results': PAPER_RESULTS['one_obstacle'],
        'policies': {'raw': r, 'curated': r}}}}
    table = format_results(results)
    assert any(line.split()[:3] == ['one_obstacle', 'raw', '1/2'] for line in table.splitlines())
    assert '60%' in table and '100%' in table
    assert 'clusters: 1, removed 12 of 100 samples' in table
    assert 'mdn' not in table and 'paper variant' not in table


@pytest.mark.parametrize('name,views', [('one_obstacle', ['y']), ('over_or_around', ['y', 'z'])])
def test_trials_figure_adds_a_side_view_in_3d(tmp_path, monkeypatch, teacher_policy, name,
                                              views):
    figures = []
    savefig = Figure.savefig

    def keep(fig, *args, **kwargs):
        figures.append(fig)
        return savefig(fig, *args, **kwargs)
    monkeypatch.setattr(Figure, 'savefig', keep)
    sc = load_scenario(name)
    evaluations = {r: evaluate(teacher_policy(sc, 2, route=r), sc, n_trials=2)
                   for r in sc.route_names[:2]}
    assert plot_trials(tmp_path / 'trials.png', sc, evaluations).is_file()
    (fig,) = figures
    axes = fig.axes
    assert len(axes) == 2 * len(views)
    for row, axis in enumerate(views):
        first = axes[2 * row]
        assert first.get_ylabel() == f'{axis} [m]'
        path = evaluations[sc.route_names[0]].paths[0]
        np.testing.assert_array_equal(first.lines[0].get_ydata(), path[:, 'xyz'.index(axis)])
