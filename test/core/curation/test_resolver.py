"""Each step of the conflict resolution, and the ConflictResolver estimator."""

import numpy as np
import pytest

from umanip_ros.core.curation.resolver import (
    ConflictResolver, branch_span, cluster_uncertain, episode_choices, find_action_choices,
    mean_nn_distance, outside_choice, select_uncertain, visit_order,
)
from umanip_ros.core.errors import ConfigError, DataError

FAST = dict(mean_steps=600, variance_steps=600)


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


def test_removal_takes_actions_farther_than_r_from_the_choice():
    actions = np.array([[0.0, 0.0], [0.05, 0.0], [0.0, 0.11], [1.0, 1.0]])
    np.testing.assert_array_equal(outside_choice(actions, np.zeros(2), 0.1),
                                  [False, False, True, True])


def test_each_demonstration_takes_the_choice_it_leaves_the_region_with():
    # 4 arrives with choice 1 and leaves with 0; 7 leaves with 1; 9 has one sample.
    assignment = np.array([1, 1, 1, 1, 0, 0, 0, 1, 1, 0, 1, 1, 1])
    member_eps = np.array([4, 4, 4, 4, 4, 4, 7, 7, 7, 7, 7, 7, 9])
    assert episode_choices(assignment, member_eps) == {4: 0, 7: 1, 9: 1}
    # with every sample voting, 4 would count as choice 1
    assert episode_choices(assignment, member_eps, exit_fraction=1.0)[4] == 1


def test_clusters_are_decided_in_the_order_the_demonstrations_reach_them():
    episodes = np.repeat([0, 1], 10)
    labels = np.full(20, -1)
    labels[[7, 8, 17, 18]] = 0      # late in both demonstrations
    labels[[1, 2, 11]] = 1          # early
    assert visit_order(labels, episodes) == [1, 0]


def test_branch_runs_until_the_demonstration_rejoins():
    in_cluster = np.array([0, 0, 1, 1, 0, 0, 0, 0, 0, 0, 0, 0], bool)
    agrees = np.array([1, 0, 0, 0, 0, 1, 0, 1, 1, 1, 1, 1], bool)
    # back to the last agreeing sample (0), forward past the lone agreement at 5 to the run at 7.
    np.testing.assert_array_equal(branch_span(in_cluster, agrees, run=3), np.arange(1, 7))
    never = np.zeros(12, bool)
    np.testing.assert_array_equal(branch_span(in_cluster, never, run=3), np.arange(0, 12))


def test_consistent_demonstrations_give_no_cluster(make_fork_demos):
    s, a, e, _ = make_fork_demos(n_demos=6, sides=[1] * 6)
    res = ConflictResolver(**FAST).fit(s, a, e)
    assert res.clusters_ == [] and res.keep_.all() and res.labels_.max() == -1


@pytest.mark.parametrize('variant', ['paper', 'consistent'])
def test_one_obstacle_gives_one_conflict_cluster(make_fork_demos, variant):
    s, a, e, sides = make_fork_demos(n_demos=8, sides=[1, 1, -1, 1, -1, 1, -1, 1],
                                     spread=0.2, dt=0.01)
    res = ConflictResolver(variant=variant, **FAST).fit(s, a, e)
    first = [c for c in res.conflict_clusters_ if c.pass_index == 0]
    # eps over all samples measures the recording rate, so the paper's radius may split the
    # region in two; the between-demonstration eps of the default variant keeps it whole.
    assert len(first) == 1 if variant == 'consistent' else len(first) >= 1
    cluster = max(first, key=lambda c: len(c.members))
    assert cluster.n_choices == 2
    # five demonstrations pass above: the densest action points up-left.
    assert cluster.chosen_action[1] > 0.2 and cluster.chosen_action[0] < -0.2
    removed = ~res.keep_
    if variant == 'paper':
        assert np.all(res.labels_[removed] >= 0)          # only inside clusters
    else:
        below = np.isin(e, np.flatnonzero(sides == -1))
        rejected = sorted(x for c in res.conflict_clusters_ for x in c.rejected_episodes)
        assert rejected == np.flatnonzero(sides == -1).tolist()
        assert not removed[~below].any()                  # the kept choice loses nothing
        # a rejected demonstration loses its branch: everything where it is below the axis.
        assert removed[below & (s[:, 1] < -0.15)].all()
        assert res.passes_[-1]['conflicts'] == 0


def test_decisions_are_invariant_to_per_axis_scaling(make_fork_demos):
    s, a, e, _ = make_fork_demos(n_demos=8, sides=[1, 1, -1, 1, -1, 1, -1, -1])
    base = ConflictResolver(**FAST).fit(s, a, e)
    scaled = ConflictResolver(**FAST).fit(s * [0.2, 3.7], a * [0.05, 11.0], e)
    np.testing.assert_array_equal(base.keep_, scaled.keep_)
    np.testing.assert_array_equal(base.labels_, scaled.labels_)
    np.testing.assert_array_equal(base.uncertain_, scaled.uncertain_)
    np.testing.assert_allclose(base.clusters_[0].chosen_action * [0.05, 11.0],
                               scaled.clusters_[0].chosen_action, rtol=1e-6)


@pytest.mark.parametrize('kwargs', [dict(tau=0), dict(m=-1), dict(r='x'), dict(bandwidth=np.nan),
                                    dict(variant='greedy'), dict(min_samples=0)])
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
