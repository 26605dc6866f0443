"""The results table: the paper's numbers beside ours, a line per policy, the curation's counts."""

from umanip_ros.core.evaluation.results import format_results, PAPER_RESULTS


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
