"""What the coach says about a fitted resolver: conflicts, verdicts, coverage hints, markers."""

import json

import numpy as np
import pytest

from umanip_ros.core.curation.feedback import (
    build_feedback, CLEAR, demonstration_names, disagreements, ROUTE, START, TIE, verdict, WEAK)
from umanip_ros.core.curation.markers import marker_specs
from umanip_ros.core.curation.resolver import ConflictResolver
from umanip_ros.core.data.dataset import Dataset

FAST = dict(uncertainty_steps=200)


@pytest.fixture
def fitted(make_waypoint_demos, around):
    """``fitted(sides, **kw)``: (resolver, dataset) of toy demonstrations past the obstacle."""
    def fit(sides, routes=None, **kw):
        s, a, e = make_waypoint_demos(routes or [around(k) for k in sides], **kw)
        ds = Dataset(s, a, e, np.arange(len(s)) * 20_000_000,
                     sources=[f'/data/s/demo_{k:03d}' for k in range(e.max() + 1)])
        return ConflictResolver(**FAST).fit(s, a, e), ds
    return fit


def test_a_verdict_says_tie_weak_or_clear():
    assert verdict([4, 4], True, 0.2) == (TIE, 0, 8)
    assert verdict([5, 4], False, 0.2) == (WEAK, 1, 9)
    # A lead of 2 among 10 voters is a fifth of them: still weak; among 11 it is not.
    assert verdict([6, 4], False, 0.2)[0] == WEAK
    assert verdict([7, 4], False, 0.2)[0] == CLEAR
    assert verdict([3, 1], False, 0.2) == (CLEAR, 2, 4)
    assert verdict([0, 2, 1], False, 0.0) == (WEAK, 1, 3)     # a lead of one is always weak
    assert verdict([0, 3, 1], False, 0.0)[0] == CLEAR


def test_a_conflict_names_its_place_choices_votes_and_who_loses_a_branch(fitted):
    res, ds = fitted([1, 1, 1, -1, -1])
    fb = build_feedback(res, ds, weak_share=0.2)
    [c] = fb.conflicts
    assert c.status == 'resolved' and c.verdict == WEAK and c.lead == 1 and c.voters == 5
    assert sorted(ch.votes for ch in c.choices) == [2, 3]
    kept = next(ch for ch in c.choices if ch.kept)
    assert kept.demonstrations == ['demo_000', 'demo_001', 'demo_002'] and kept.votes == 3
    assert kept.action['vy'] > 0                              # the way above the obstacle
    assert c.loses_branch == ['demo_003', 'demo_004'] == fb.rejected
    # Where: the cluster's centre and extent in state units, between the start and the fork.
    assert set(c.center) == {'x', 'y'} and 0.3 < c.center['x'] < 1.0
    assert c.extent['x'][0] <= c.center['x'] <= c.extent['x'][1]
    assert '3 against 2: a weak majority for the way of demo_000' in c.advice
    assert '1 more demonstration(s) the way of demo_003 would tie it' in c.advice
    status = json.loads(json.dumps(fb.to_dict()))
    assert status['demonstrations'] == 5 and not status['no_conflict']
    assert status['conflicts'][0]['loses_branch'] == ['demo_003', 'demo_004']
    assert 'a weak majority' in fb.summary() and fb.lines()[1].startswith('conflict at x ')


def test_a_tie_is_called_a_tie(fitted):
    res, ds = fitted([1, -1, 1, -1, 1, -1])
    [c] = build_feedback(res, ds).conflicts
    assert c.verdict == TIE and c.tie and [ch.votes for ch in c.choices] == [3, 3]
    assert c.advice.startswith('3 against 3: a tie, one more demonstration decides')


def test_a_consistent_session_says_no_conflict(fitted):
    res, ds = fitted([1] * 6)
    fb = build_feedback(res, ds)
    assert fb.conflicts == [] and fb.to_dict()['no_conflict']
    assert 'no conflict' in fb.summary() and fb.rejected == []


def test_the_start_region_where_few_start_is_a_start_hint(make_waypoint_demos, around):
    # Five start near y = 0 (within 0.08), a sixth alone at y = 0.4; all go the same way.
    s, a, e = make_waypoint_demos([around(1)] * 5)
    s2, a2, _ = make_waypoint_demos([around(1)], seed=9, start=(0.9, 0.4), spread=0.0)
    s, a, e = np.concatenate([s, s2]), np.concatenate([a, a2]), np.r_[e, np.full(len(s2), 5)]
    ds = Dataset(s, a, e, np.arange(len(s)), sources=[f'demo_{k:03d}' for k in range(6)])
    res = ConflictResolver(**FAST).fit(s, a, e)
    fb = build_feedback(res, ds, min_cover=2)
    starts = [h for h in fb.hints if h.kind == START]
    assert starts and min(h.covered_by for h in starts) <= 1
    assert all(h.where['y'] > 0.1 for h in starts)          # where the five start: covered
    assert starts[0].text.startswith('demonstrate from here: start near x ')
    # min_cover 1: only the cells nobody covers (between the five and the sixth) are thin.
    assert all(h.covered_by == 0 for h in build_feedback(res, ds, min_cover=1).hints)


def test_a_thin_kept_route_is_a_route_hint_and_min_cover_sets_thin(fitted):
    res, ds = fitted([1, 1])
    hints = build_feedback(res, ds, min_cover=3).hints
    route = [h for h in hints if h.kind == ROUTE]
    assert route and route[0].covered_by <= 2 and len(route[0].path) >= 2
    assert route[0].text.startswith('demonstrate along the kept route from x ')
    assert build_feedback(res, ds, min_cover=1).hints == []
    assert build_feedback(res, ds, min_cover=3, max_hints=0).hints == []


def test_names_of_demonstrations_from_their_bags():
    assert demonstration_names(['/a/demo_000', '/a/demo_001.mcap', '/a/x', '/a/x']) == \
        ['demo_000', 'demo_001', 'x#1', 'x#2']


def test_disagreements_compare_votes_and_losers_not_mode_order():
    report = [{'status': 'resolved', 'votes': [3, 2], 'kept_choice': 0, 'tie': False,
               'rejected_episodes': [3, 4]},
              {'status': 'no choice', 'votes': None, 'rejected_episodes': []}]
    same = [{'status': 'resolved', 'votes': [2, 3], 'kept_choice': 1, 'tie': False,
             'rejected_episodes': [3, 4]}]
    assert disagreements(same, report) == []
    other = [dict(same[0], rejected_episodes=[4])]
    assert 'conflict 0' in disagreements(other, report)[0]
    assert disagreements([], report) == ['0 conflict(s) against 1 in the report']


def test_markers_show_clusters_an_arrow_per_choice_sized_by_its_count_and_the_hints(fitted):
    res, ds = fitted([1, 1, 1, -1, -1])
    fb = build_feedback(res, ds, min_cover=4)
    specs = marker_specs(fb)
    arrows = [m for m in specs if m.ns == 'choices']
    assert len(arrows) == 2 and all(m.type == 'arrow' and m.points.shape == (2, 3)
                                    for m in arrows)
    length = {m.color: np.linalg.norm(m.points[1] - m.points[0]) for m in arrows}
    kept, lost = max(length, key=lambda c: c[1]), min(length, key=lambda c: c[1])
    assert length[kept] > length[lost]                          # 3 votes against 2
    assert {m.ns for m in specs} == {'uncertain', 'clusters', 'choices', 'coverage'}
    assert any(m.type == 'text' and 'weak majority' in m.text for m in specs)
    # The markers lie where the samples are: the plane of the state, z from the positions.
    cluster = next(m for m in specs if m.type == 'sphere_list')
    assert np.allclose(cluster.points[:, 2], 0.0)
    empty = build_feedback(res, ds)
    empty.demonstrations = 0
    assert marker_specs(empty) == []
