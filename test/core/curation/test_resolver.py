"""Each step of the conflict resolution, the ConflictResolver estimator, and its failure modes."""

import numpy as np
import pytest
from scipy.spatial import cKDTree

from umanip_ros.core.curation.resolver import (
    NO_CHOICE, RESOLVED, ConflictResolver, _mean_shift, cluster_uncertain, find_action_choices,
    mean_nn_distance, outside_choice, select_uncertain,
)
from umanip_ros.core.errors import ConfigError, DataError

FAST = dict(uncertainty_steps=600)


def rejected(res):
    return sorted({e for c in res.clusters_ for e in c.rejected_episodes})


def whole(res, episodes):
    """The demonstrations kept from their start to their end."""
    return [int(k) for k in np.unique(episodes) if res.keep_[episodes == k].all()]


# ----------------------------------------------------------------------------- the steps

def test_tau_selects_samples_strictly_above_it():
    np.testing.assert_array_equal(select_uncertain([0.1, 0.4, 0.41, 2.0], 0.4),
                                  [False, False, True, True])


def test_eps_is_the_mean_nearest_neighbour_distance():
    g = np.stack(np.meshgrid(np.arange(5) * 0.1, np.arange(4) * 0.1), -1).reshape(-1, 2)
    assert mean_nn_distance(g) == pytest.approx(0.1)


def test_eps_between_demonstrations_ignores_the_recording_rate():
    t = np.arange(0, 1, 0.001)
    a = np.stack([t, np.zeros_like(t)], 1)
    b = np.stack([t, np.full_like(t, 0.3)], 1)
    states = np.concatenate([a, b])
    episodes = np.repeat([0, 1], len(t))
    assert mean_nn_distance(states) == pytest.approx(0.001)
    assert mean_nn_distance(states, episodes) == pytest.approx(0.3)


def test_dbscan_finds_the_uncertain_regions_only():
    rng = np.random.default_rng(0)
    blob1 = rng.normal([0, 0], 0.02, (30, 2))
    blob2 = rng.normal([1, 1], 0.02, (30, 2))
    lonely = np.array([[5.0, 5.0]])
    states = np.concatenate([blob1, blob2, lonely, rng.normal([0, 0], 0.02, (30, 2))])
    uncertain = np.r_[np.ones(61, bool), np.zeros(30, bool)]
    labels = cluster_uncertain(states, uncertain, radius=0.1, min_samples=3)
    assert len(set(labels[:30])) == 1 and len(set(labels[30:60])) == 1
    assert labels[0] != labels[30] and labels[0] >= 0
    assert labels[60] == -1                   # uncertain but alone: noise
    assert np.all(labels[61:] == -1)          # certain samples are never clustered


def test_bimodal_cluster_chooses_its_density_peak():
    rng = np.random.default_rng(1)
    major = rng.normal([-0.6, 0.6], 0.05, (140, 2))
    minor = rng.normal([-0.6, -0.6], 0.05, (60, 2))
    choices = find_action_choices(np.concatenate([major, minor]), bandwidth=0.15)
    assert choices.n_choices == 2
    np.testing.assert_allclose(choices.chosen, [-0.6, 0.6], atol=0.03)
    np.testing.assert_allclose(choices.modes[1], [-0.6, -0.6], atol=0.03)
    assert choices.counts[0] == 140 and choices.counts[1] == 60


def test_unimodal_cluster_has_one_choice():
    rng = np.random.default_rng(2)
    choices = find_action_choices(rng.normal([0.3, 0.1], 0.05, (100, 2)), bandwidth=0.15)
    assert choices.n_choices == 1


@pytest.mark.parametrize('dims', [2, 3, 6])
def test_mean_shift_is_the_fixed_point_iteration_of_the_gaussian_kernel(dims):
    """Bit for bit what the iteration written with broadcasting gives (``_mean_shift`` sums
    the squared distances one axis at a time to spare the 3-D temporaries)."""
    rng = np.random.default_rng(dims)
    support = np.concatenate([rng.normal(0.5, 0.1, (150, dims)),
                              rng.normal(-0.5, 0.1, (90, dims))])
    x, inv = support[::3].copy(), 1.0 / (2.0 * 0.15 ** 2)
    for _ in range(200):
        w = np.exp(-((x[:, None, :] - support[None]) ** 2).sum(-1) * inv)
        new = (w @ support) / np.maximum(w.sum(axis=1, keepdims=True), 1e-300)
        done = np.max(np.abs(new - x)) < 1e-7
        x = new
        if done:
            break
    np.testing.assert_array_equal(_mean_shift(support[::3], support, 0.15), x)


def test_removal_takes_actions_farther_than_r_from_the_choice():
    actions = np.array([[0.0, 0.0], [0.05, 0.0], [0.0, 0.11], [1.0, 1.0]])
    np.testing.assert_array_equal(outside_choice(actions, np.zeros(2), 0.1),
                                  [False, False, True, True])


# ----------------------------------------------------------------------------- the estimator

def test_consistent_demonstrations_give_no_conflict(make_fork_demos):
    s, a, e, _ = make_fork_demos(n_demos=6, sides=[1] * 6)
    res = ConflictResolver(**FAST).fit(s, a, e)
    assert res.keep_.all() and not res.resolved_ and not res.unresolved_
    assert len(res.passes_) == 1


@pytest.mark.parametrize('variant', ['paper', 'consistent'])
def test_one_obstacle_gives_one_conflict_cluster(make_fork_demos, variant):
    sides = np.array([1, 1, -1, 1, -1, 1, -1, 1])
    s, a, e, _ = make_fork_demos(n_demos=8, sides=sides, spread=0.2, dt=0.01)
    res = ConflictResolver(variant=variant, **FAST).fit(s, a, e)
    # eps over all samples measures the recording rate, so the paper's radius may split the
    # region in two; the between-demonstration eps of the default variant keeps it whole (its
    # other clusters are the turns at the waypoints, where every demonstration turns alike).
    if variant == 'consistent':
        first = [c for c in res.resolved_ if c.pass_index == 0]
        assert len(first) == 1
        assert all(c.status == NO_CHOICE for c in res.conflict_clusters_ if c not in first)
    else:
        first = [c for c in res.conflict_clusters_ if c.pass_index == 0]
        assert len(first) >= 1
    cluster = max(first, key=lambda c: len(c.members))
    assert cluster.n_choices == 2
    # five demonstrations pass above: the kept action points up-left.
    assert cluster.chosen_action[1] > 0.2 and cluster.chosen_action[0] < -0.2
    removed = ~res.keep_
    if variant == 'paper':
        assert res.tau_ == 0.4
        assert np.all(res.labels_[removed] >= 0)          # only inside clusters
    else:
        below = np.isin(e, np.flatnonzero(sides == -1))
        assert rejected(res) == np.flatnonzero(sides == -1).tolist()
        assert not removed[~below].any()                  # the kept choice loses nothing
        # A rejected demonstration loses its branch where it runs beside the kept ones (near
        # the start, where it turns the other way); far from them it conflicts with nothing.
        assert removed[below & (s[:, 0] > 0.75)].mean() > 0.9
        z = res.state_normalizer_.transform(s)
        dist = cKDTree(z[~below]).query(z, k=1)[0]
        assert cluster.near >= 3 * res.eps_ * res.m
        assert np.all(dist[removed] <= cluster.near)
        assert not removed[below & (dist > cluster.near)].any()
        assert cluster.status == RESOLVED and cluster.votes.tolist()[:2] == [5, 3]
        assert res.passes_[-1]['removed'] == 0


def test_decisions_are_invariant_to_per_axis_scaling(make_fork_demos):
    s, a, e, _ = make_fork_demos(n_demos=8, sides=[1, 1, -1, 1, -1, 1, -1, -1])
    base = ConflictResolver(**FAST).fit(s, a, e)
    scaled = ConflictResolver(**FAST).fit(s * [0.2, 3.7], a * [0.05, 11.0], e)
    np.testing.assert_array_equal(base.keep_, scaled.keep_)
    np.testing.assert_array_equal(base.labels_, scaled.labels_)
    np.testing.assert_array_equal(base.uncertain_, scaled.uncertain_)
    assert base.tau_ == scaled.tau_
    np.testing.assert_allclose(base.clusters_[0].chosen_action * [0.05, 11.0],
                               scaled.clusters_[0].chosen_action, rtol=1e-6)


def test_rows_in_any_order_give_the_same_decisions(make_fork_demos):
    s, a, e, _ = make_fork_demos(n_demos=6, sides=[1, -1, 1, -1, 1, 1])
    base = ConflictResolver(**FAST).fit(s, a, e)
    # Demonstrations interleaved (time order within each kept): decisions map back row by row.
    order = np.r_[np.flatnonzero(e % 2 == 0), np.flatnonzero(e % 2 == 1)]
    shuffled = ConflictResolver(**FAST).fit(s[order], a[order], e[order])
    np.testing.assert_array_equal(base.keep_[order], shuffled.keep_)
    np.testing.assert_array_equal(base.uncertainty_[order], shuffled.uncertainty_)


@pytest.mark.parametrize('kwargs', [dict(tau=-1), dict(m=-1), dict(r='x'), dict(bandwidth=np.nan),
                                    dict(variant='greedy'), dict(min_samples=0),
                                    dict(tau_factor=0), dict(smoothing=-0.5),
                                    dict(separation=0)])
def test_bad_parameters_are_named(kwargs, make_fork_demos):
    s, a, e, _ = make_fork_demos(n_demos=2)
    with pytest.raises(ConfigError, match=list(kwargs)[0]):
        ConflictResolver(**kwargs).fit(s, a, e)


def test_bad_data_is_refused():
    with pytest.raises(DataError, match='NaN'):
        ConflictResolver().fit(np.array([[0.0, np.nan]] * 3), np.zeros((3, 2)))
    with pytest.raises(DataError, match='rows'):
        ConflictResolver().fit(np.zeros((3, 2)), np.zeros((4, 2)))
    with pytest.raises(DataError, match='episodes'):
        ConflictResolver().fit(np.zeros((3, 2)), np.zeros((3, 2)), episodes=[0, 1])


def test_public_import_path():
    from umanip_ros.core import ConflictResolver as exported
    assert exported is ConflictResolver


# ----------------------------------------------------------------------------- failure modes

def test_threshold_adapts_to_the_noise_floor(make_waypoint_demos):
    # A shallow detour, then a steep climb that every demonstration shares: the climb sets the
    # scale of vy, and the two choices of the detour differ by less than the paper's tau notices.
    sides = [1, -1] * 4
    s, a, e = make_waypoint_demos([[(0.4, 0.12 * k), (0.0, 0.12 * k), (-0.2, 0.0),
                                    (-0.3, 0.9), (-0.8, 0.9)] for k in sides])
    res = ConflictResolver(**FAST).fit(s, a, e)
    assert res.tau_ == pytest.approx(max(4.0 * res.noise_floor_, 0.15 ** 2))
    assert res.noise_floor_ == pytest.approx(np.median(res.uncertainty_))
    assert res.uncertainty_.max() < 0.4 and res.tau_ < 0.4
    assert res.resolved_ and len(rejected(res)) == 4
    fixed = ConflictResolver(tau=0.4, **FAST).fit(s, a, e)
    assert fixed.tau_ == 0.4 and fixed.keep_.all()        # the paper's tau sees nothing
    assert ConflictResolver(variant='paper', **FAST).fit(s, a, e).tau_ == 0.4


def test_two_demonstrations_per_choice_are_enough(make_waypoint_demos, around):
    # Starting from about the same point (2 cm in plane units), two go each way.
    for sides in ([1, -1, -1, 1], [1, -1, 1, -1]):
        s, a, e = make_waypoint_demos([around(k) for k in sides], spread=0.02)
        res = ConflictResolver(**FAST).fit(s, a, e)
        assert len(res.resolved_) == 1, sides
        assert len(rejected(res)) == 2 and len(whole(res, e)) == 2


def test_the_majority_wins(make_waypoint_demos, around):
    sides = [1, 1, -1, 1, 1, -1, 1, 1, -1, 1]
    s, a, e = make_waypoint_demos([around(k) for k in sides])
    res = ConflictResolver(**FAST).fit(s, a, e)
    assert rejected(res) == [i for i, k in enumerate(sides) if k == -1]
    decided = res.resolved_[0]
    assert sorted(decided.votes[decided.votes > 0].tolist()) == [3, 7] and not decided.tie


def test_a_tie_is_called_a_tie(make_waypoint_demos, around):
    s, a, e = make_waypoint_demos([around(k) for k in (1, -1, 1, -1, 1, -1)])
    res = ConflictResolver(**FAST).fit(s, a, e)
    decided = res.resolved_[0]
    assert decided.tie and sorted(decided.votes[decided.votes > 0].tolist()) == [3, 3]
    assert 'a tie' in decided.summary()


def test_a_turn_is_reported_and_nothing_is_removed(make_waypoint_demos):
    # One route with a sharp turn: the action changes abruptly, but every demonstration turns
    # the same way, so there is no choice to make.
    s, a, e = make_waypoint_demos([[(0.0, 0.0), (0.6, 0.6), (-0.6, 0.9)]] * 6)
    lines = []
    res = ConflictResolver(log=lines.append, **FAST).fit(s, a, e)
    assert res.keep_.all()
    several = [c for c in res.clusters_ if c.n_choices > 1]
    assert several and all(c.status == NO_CHOICE and 'not a choice' in c.reason
                           for c in several)
    assert any('not a choice' in line for line in lines)
    assert len(res.passes_) == 1          # a pass that changes nothing is the last


def test_decisions_at_successive_conflicts_agree(make_waypoint_demos):
    # Two forks in a row, every combination twice: up or down past the first obstacle, meet at
    # the origin, up or down past the second.
    def route(first, second):
        return [(0.55, 0.45 * first), (0.25, 0.45 * first), (0.0, 0.0),
                (-0.25, 0.45 * second), (-0.55, 0.45 * second), (-0.9, 0.0)]
    combos = [(1, 1), (1, -1), (-1, 1), (-1, -1)] * 2
    s, a, e = make_waypoint_demos([route(*c) for c in combos])
    res = ConflictResolver(**FAST).fit(s, a, e)
    first, second = res.resolved_
    # Those rejected at the first conflict do not vote at the second.
    assert second.votes.sum() == len(combos) - len(first.rejected_episodes)
    assert set(res.rejected_) == set(first.rejected_episodes) | set(second.rejected_episodes)
    kept = whole(res, e)
    assert kept and len({combos[k] for k in kept}) == 1   # one route from start to goal
    assert set(kept).isdisjoint(res.rejected_)
    # Every kept sample lies on that route (near a sample of a whole demonstration) or far from
    # it, where it conflicts with nothing kept.
    z = res.state_normalizer_.transform(s)
    radius = res.eps_ * res.m
    dist = cKDTree(z[np.isin(e, kept)]).query(z[res.keep_], k=1)[0]
    near = min(c.near for c in res.resolved_)
    assert np.all((dist <= radius) | (dist > near))
    strict = ConflictResolver(separation=None, **FAST).fit(s, a, e)
    dist = cKDTree(z[np.isin(e, whole(strict, e))]).query(z[strict.keep_], k=1)[0]
    assert dist.max() <= radius and strict.keep_.sum() < res.keep_.sum()


def test_a_demonstration_just_outside_the_region_follows_its_choice(make_waypoint_demos, around):
    # Five demonstrations start together; one (index 5) starts far below them and goes the
    # rejected way.  It never enters the uncertain region, yet it made the rejected choice.
    s, a, e = make_waypoint_demos([around(k) for k in (1, 1, 1, -1, -1)], spread=0.02)
    s2, a2, _ = make_waypoint_demos([around(-1)], seed=9, start=(0.9, -0.3), spread=0.0)
    s, a, e = np.concatenate([s, s2]), np.concatenate([a, a2]), np.r_[e, np.full(len(s2), 5)]
    res = ConflictResolver(**FAST).fit(s, a, e)
    decided = res.resolved_[0]
    assert 5 in decided.followers and 5 in decided.rejected_episodes
    assert sorted(decided.votes[decided.votes > 0].tolist()) == [3, 3]
    assert whole(res, e) == [0, 1, 2]


def test_warm_start_continues_from_the_previous_fit(make_waypoint_demos, around):
    s, a, e = make_waypoint_demos([around(k) for k in (1, -1, 1, -1, 1)])
    res = ConflictResolver(warm_start=True, **FAST)
    res.fit(s[e < 4], a[e < 4], e[e < 4])
    first = res.network_
    res.fit(s, a, e)
    assert res.network_ is not first and rejected(res) == [1, 3]
    # The same decisions as a fit from scratch; a few samples at the edge of the removed
    # branch may differ, since the networks differ (2 % of them here).
    cold = ConflictResolver(**FAST).fit(s, a, e)
    assert rejected(cold) == rejected(res)
    assert np.mean(cold.keep_ == res.keep_) > 0.97


def test_a_warm_fit_trains_warm_steps_in_every_pass(make_waypoint_demos, around):
    s, a, e = make_waypoint_demos([around(k) for k in (1, -1, 1, -1, 1)])
    steps = []
    res = ConflictResolver(warm_start=True, warm_steps=40, **FAST,
                           progress=lambda label, step, n, loss, eta: steps.append(n))
    res.fit(s[e < 4], a[e < 4], e[e < 4])
    assert min(steps) > 40
    steps.clear()
    res.fit(s, a, e)
    assert set(steps) == {40} and len(res.passes_) >= 2
    with pytest.raises(ConfigError, match='warm_steps'):
        ConflictResolver(warm_steps=0).fit(s, a, e)


def test_a_conflict_between_rejected_branches_is_resolved_too(make_waypoint_demos):
    # Five go above the obstacle; four go below, where two of them pass a second obstacle on
    # one side and two on the other, far from the kept route above.
    upper = [(0.4, 0.6), (-0.3, 0.6), (-0.8, 0.0)]

    def lower(k):
        return [(0.4, -0.6), (0.0, -0.6), (-0.25, -0.6 + 0.3 * k), (-0.5, -0.6), (-0.8, 0.0)]
    routes = [upper] * 5 + [lower(1), lower(1), lower(-1), lower(-1)]
    s, a, e = make_waypoint_demos(routes, spread=0.02)
    res = ConflictResolver(**FAST).fit(s, a, e)
    assert whole(res, e) == [0, 1, 2, 3, 4]
    among = [c for c in res.resolved_ if 'rejected before' in c.reason]
    assert among and set(among[0].rejected_episodes) in ({5, 6}, {7, 8})
    # The losers of that second conflict keep only what agrees with the kept route.
    losers = np.isin(e, among[0].rejected_episodes)
    z = res.state_normalizer_.transform(s)
    dist = cKDTree(z[e < 5]).query(z, k=1)[0]
    assert not res.keep_[losers & (dist > res.eps_ * res.m)].any()
