"""The results table: the paper's numbers beside ours, a line per policy, the curation's counts."""

import pytest

from umanip_ros.core.evaluation.results import format_results
from umanip_ros.core.evaluation.trials import summarize, Trial
from umanip_ros.core.task.scenario import load_scenario


@pytest.fixture
def scenario():
    return load_scenario('one_obstacle')


def test_table(scenario):
    a = Trial(scenario, scenario.start_center_m, 0.0)
    a.pose(5.0, scenario.goal_center_m)
    b = Trial(scenario, scenario.start_center_m, 0.0)
    b.touch(1.0, 'x')
    r = summarize(scenario, [a, b])
    results = {'scenarios': {'one_obstacle': {
        'clusters': 1, 'removed': 12, 'samples': 100, 'demonstrations': 10,
        'paper_results': {'raw': 0.6, 'curated': 1.0},
        'policies': {'raw': r.to_dict(), 'curated': r.to_dict()}}}}
    table = format_results(results)
    assert any(line.split()[:3] == ['one_obstacle', 'raw', '1/2'] for line in table.splitlines())
    assert '60%' in table and '100%' in table
    assert 'clusters: 1, removed 12 of 100 samples' in table
    assert 'mdn' not in table
